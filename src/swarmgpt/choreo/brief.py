"""The brief: a person's words read as measurable targets per part of the song.

:func:`read_request` reads the words alone (no song needed) into :class:`Intent` s: an energy
level (calm … explosive), motions wanted or not wanted (named primitives and formations), a
change of a measure relative to the current version (faster/slower, higher/lower,
wider/tighter, more/less circling, more/less variety, bigger/smaller motions), a number beyond
the limits, each with the scope the words name ("the chorus", "the ending", "section B",
"after 0:30", "everything"). It is a lexicon with negation, complaint and scope rules, and
readings composed of a raising or lowering word and a measure's noun ("double the pace", "tired
of all the rotating"), so it holds up to paraphrase: "faster", "pick up the pace", "it drags",
"too sluggish" and "not so slow" all read as *faster*; "too close to the floor" as *higher*;
"no spirals" as *avoid spiral*.

:func:`make_brief` resolves the scopes against the song's parts and fills in the music's
default energy where the words are silent; the designer checks every answer against it with
:mod:`swarmgpt.choreo.measures`.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

#: Measures a refinement can move, with the words that name them in reports.
CHANGE_WORDS = {
    "speed": ("faster", "slower"), "height": ("higher", "lower"), "spread": ("wider", "tighter"),
    "circling": ("more circling", "less circling"), "variety": ("more variety", "less variety"),
    "amplitude": ("bigger motions", "smaller motions"),
}
#: Energy levels by name, in [0, 1].
LEVELS = {"still": 0.0, "calm": 0.15, "moderate": 0.45, "lively": 0.75, "explosive": 1.0}

# --- the lexicon ---------------------------------------------------------------------------
# Composed readings first: a word that raises or lowers ("more", "double", "tone down", "not
# enough", "tired of") followed by a noun that names a measure ("pace", "altitude", "room",
# "rotations", "monotony"). Composing the two covers phrasings no list of whole phrases holds.
#: Nouns per measure, with the direction they name ("monotony" is variety's opposite).
_MEASURE_NOUNS: dict[str, list[tuple[str, int]]] = {
    "speed": [(r"speed|pace|tempo|velocity|urgency|momentum|haste", 1)],
    "height": [(r"height|altitude|elevation", 1)],
    "spread": [(r"spacing|room|distances?(?: between (?:them|the drones|drones))?|gaps?|separation|"
                r"space(?: between (?:them|the drones|drones))?|of the (?:stage|room|space|hall|arena|floor)", 1)],
    "circling": [(r"circles|circling|spins|spinning|rotations?|rotating|twirls|twirling|swirls|swirling|"
                  r"orbits|orbiting|loops|looping|revolutions|revolving|whirling|circular (?:motion|"
                  r"movement|moves|paths)", 1)],
    "variety": [(r"variety|variation|diversity|novelty|(?:kinds|types|sorts) of (?:moves|motions?|figures)|"
                 r"different (?:moves|motions|figures)|changes|transitions|switches", 1),
                (r"monotony|repetition|sameness|predictability", -1)],
    "amplitude": [(r"amplitudes?|(?:size|range|scale) of (?:the )?(?:moves|motions?|movements?|gestures)|"
                   r"range of motion", 1)],
}
_RAISE = (r"more|increase|raise|boost|crank up|pump up|bump up|ramp up|step up|turn up|up|add|double|push|"
          r"bigger|larger|wider|longer|lacks?|lacking|needs? more|"
          r"triple|extra|greater|heighten|maximi[sz]e|give(?: them| the drones| it)?|lots of|plenty of|"
          r"not enough")
_LOWER = (r"less|fewer|reduce|lower|decrease|cut(?: down on| back on)?|drop|slash|dial back|dial down|"
          r"scale back|scale down|tone down|turn down|tame|halve|limit|minimi[sz]e|shrink|trim|curb|lose|"
          r"remove|get rid of|too much|too many|enough with|no more|quit|tired of|sick of|fed up with|"
          r"smaller|narrower|shorter|pull back on|back off(?: on)?|go easy on|ease off(?: on)?|hold back on|"
          r"replace|swap out|not so many|"
          r"had enough of|not so much|not as much")
_FILLER = (r"(?: (?:the|some|a bit|a little|of|all|all the|a lot|much|way|any|bit|a|little|their|its|on|"
           r"a few|few|several|a couple of|couple of))*")
_BACK_OFF = r"(?:dial|turn|scale|bring|take|knock|wind|pull|ease|tone) (?:the |their )?"
#: Who a verb can act on: "bring them down", "drop the drones down", "lift everything up".
_OBJ = r"(?:them|it|everything|the drones|the show|the swarm|the formation|all of them|the whole thing|all)"
_CIRCLE_VERBS = (r"spin(?:s|ning)?|twirl(?:s|ing)?|loop(?:s|ing)?|orbit(?:s|ing)?|rotat(?:e|es|ing)|"
                 r"circl(?:e|es|ing)|revolv(?:e|es|ing)|swirl(?:s|ing)?|whirl(?:s|ing)?|turn(?:s|ing)?|"
                 r"go(?:es|ing)? (?:round|around)")


def _composed_readings() -> list[tuple[str, str, int, str]]:
    out = []
    for measure, nouns in _MEASURE_NOUNS.items():
        for noun, polarity in nouns:
            out.append((f"(?:{_RAISE}){_FILLER} (?:{noun})|{_BACK_OFF}(?:{noun}) up", measure, polarity, "cmp"))
            out.append((f"(?:{_LOWER}){_FILLER} (?:{noun})|{_BACK_OFF}(?:{noun}) (?:back|down)|"
                        f"(?:the )?(?:{noun}) (?:is|are|gets?|feels?|seems?) (?:too much|excessive|overdone)",
                        measure, -polarity, "cmp"))
    moves = r"(?: the| their| its)? (?:moves|motions?|movements?|gestures|swings|figures)"
    out.append((f"(?:{_BACK_OFF})?(?:moves|motions?|movements?|gestures) down", "amplitude", -1, "cmp"))
    out.append((f"(?:bring|drop|take|move|get|put|send|lower|ease|set) (?:{_OBJ} )?(?:down|lower)(?! to)|"
                r"closer to the (?:\w+ )?(?:floor|ground)", "height", -1, "cmp"))
    out.append((f"(?:bring|take|move|get|put|send|lift|raise|fly) (?:{_OBJ} )?(?:up|higher)(?! to)|"
                r"(?:further|farther|higher|more) (?:up )?above the (?:\w+ )?(?:stage|floor|ground|audience|crowd|heads)",
                "height", 1, "cmp"))
    out.append((r"(?:formations?|shapes?|circles?|swarm|rings?) (?:is |are |looks? |seems? )?"
                r"(?:too |so |a bit |rather |way too )(?:small|tiny|narrow)", "spread", 1, "cmp"))
    out.append((r"(?:formations?|shapes?|circles?|swarm|rings?) (?:is |are |looks? |seems? )?"
                r"(?:too |so |a bit |rather |way too )(?:big|large|wide|huge)", "spread", -1, "cmp"))
    out.append((r"(?:closer|nearer) (?:to )?(?:each other|one another|together)|"
                f"(?:pull|bring|draw|gather|keep|get) (?:{_OBJ} )?(?:together|closer|nearer)(?! to the)",
                "spread", -1, "cmp"))
    out.append((f"(?:amplify|enlarge|magnify|exaggerate|scale up|blow up|supersize){moves}|"
                r"swing (?:wider|bigger|larger|further|more)", "amplitude", 1, "cmp"))
    out.append((f"(?:tame|scale back|scale down|tone down|dial down|shrink|soften|rein in){moves}|"
                r"swing (?:less|smaller|narrower)|more delicate|more refined", "amplitude", -1, "cmp"))
    out.append((f"(?:{_CIRCLE_VERBS})(?: (?:them|it|the drones|around|round|about|in circles)){{0,2}} "
                r"(?:more|a lot|lots)|(?:want|let|have|get|make) (?:them|the drones|it|the swarm) "
                f"(?:to )?(?:{_CIRCLE_VERBS})", "circling", 1, "cmp"))
    out.append((f"(?:{_CIRCLE_VERBS})(?: (?:them|it|the drones|around|round|about|in circles)){{0,2}} "
                r"(?:less|fewer|too much|so much|too often|all the time)", "circling", -1, "cmp"))
    return out


# Each entry: phrase (regular expression over normalised words) -> (measure, polarity, type).
# "cmp" words ask for a change in their own direction ("faster", "speed up"); "state" words
# describe ("fast", "cramped"): after a complaint marker ("too", "so", "it is") they ask for the
# opposite, with "not ... enough" for their own direction, and bare they ask for their own.
_CHANGE_LEXICON: list[tuple[str, str, int, str]] = _composed_readings() + [
    # nouns with a quantifier first, so that "lower the speed" is about speed, not height
    (r"(?:more|increase(?: the)?|raise(?: the)?|higher|boost(?: the)?|crank up(?: the)?|up the|add) "
     r"(?:speed|pace|tempo|velocity)|(?:speed|pace|tempo) (?:it )?up", "speed", 1, "cmp"),
    (r"(?:less|reduce(?: the)?|lower(?: the)?|decrease(?: the)?|cut(?: the)?|drop(?: the)?|slash(?: the)?) "
     r"(?:speed|pace|tempo|velocity)|too much speed", "speed", -1, "cmp"),
    (r"(?:more|increase(?: the)?|raise(?: the)?|add|gain|extra|greater) (?:height|altitude|elevation)",
     "height", 1, "cmp"),
    (r"(?:less|reduce(?: the)?|lower(?: the)?|decrease(?: the)?|cut(?: the)?|drop(?: the)?) "
     r"(?:height|altitude|elevation)", "height", -1, "cmp"),
    (r"(?:more|increase(?: the)?|bigger|larger|wider) (?:spacing|gaps?|space between|distance between)",
     "spread", 1, "cmp"),
    (r"(?:less|reduce(?: the)?|decrease(?: the)?|smaller|narrower) (?:spacing|gaps?|space between|"
     r"distance between)", "spread", -1, "cmp"),
    (r"(?:formations?|circles?|shapes?|swarm|rings?) (?:\w+ )?(?:bigger|larger|wider|broader)", "spread", 1, "cmp"),
    (r"(?:formation|circle|shape|swarm|ring) (?:smaller|tighter|narrower)", "spread", -1, "cmp"),
    (r"(?:tone|dial) down the (?:moves|motions?|movements?|gestures)|gentler (?:moves|motions|gestures)",
     "amplitude", -1, "cmp"),
    (r"(?:increase(?: the)?|bigger|larger|more) amplitudes?", "amplitude", 1, "cmp"),
    (r"(?:reduce(?: the)?|smaller|less|decrease(?: the)?) amplitudes?", "amplitude", -1, "cmp"),
    # speed
    (r"faster|quicker|speedier|swifter|brisker|zippier|snappier|hastier|rapider", "speed", 1, "cmp"),
    (r"speed (?:it |things |everything )?up|pick up the pace|step on it|hurry(?: up)?|accelerate|"
     r"up the tempo|up the pace|more quickly|more rapidly|at a quicker pace|with more pace|move quicker|"
     r"get a move on|liven (?:it |things )?up|livelier|more lively|more energetic|more energy|punchier|"
     r"more urgent|less lazy|less sluggish|quicken|hasten", "speed", 1, "cmp"),
    (r"more gradual(?:ly)?|gradual|glide|gliding", "speed", -1, "cmp"),
    (r"slower|slow (?:it |things |everything )?down|calm (?:it |things |everything )?down|calmer|"
     r"more slowly|less hurried|less rushed|less frantic|less hectic|ease off|ease up|take it easy|"
     r"decelerate|more relaxed|more leisurely|more gently|gentler|less energetic|less energy|mellower|"
     r"tone (?:it )?down|dial (?:it )?back|chill out|more chill|less fast|not so fast|unhurried|"
     r"lazier|relax", "speed", -1, "cmp"),
    (r"rushed|rushing|hurried|frantic|hectic|manic|breakneck|too much going on|nervous|jittery|"
     r"zoom(?:s|ing)? (?:around|about)|whizz(?:es|ing)? (?:around|about)",
     "speed", 1, "gripe"),
    (r"sluggish|lethargic|plodding|snail'?s pace|glacial|lifeless|drags(?: on)?|dragging|crawls?|"
     r"crawling|sedate|sleepy|static|dull|dawdl(?:e|es|ing)|drag(?:s|ging)? (?:their|its) feet|nothing happens|not much happens|half asleep|slow motion",
     "speed", -1, "gripe"),
    (r"fast|quick|rapid|speedy|swift|zippy|brisk|hyper", "speed", 1, "state"),
    (r"slow|slowly|lazy|leisurely", "speed", -1, "state"),
    # height
    (r"higher|taller|loftier|raise(?: it| them| the drones| the show| everything| the formation)?(?: up)?|"
     r"lift(?: it| them| the drones| the show| everything)?(?: up)?|elevate|go up|fly up|move up|come up|"
     r"climb|soar|up high|higher up|further up|farther up|more altitude|gain altitude|"
     r"further from the (?:floor|ground)|away from the (?:floor|ground)|off the (?:floor|ground)|"
     r"toward(?:s)? the ceiling|up in the air|closer to the ceiling|up top|less low|^up(?: up)*$",
     "height", 1, "cmp"),
    (r"lower (?:it|them|the drones|the show|everything|the formation)|lower down|go down|fly down|"
     r"bring (?:them |it |the drones |everything )?down|"
     r"move down|come down|descend|sink|drop down|closer to the (?:floor|ground)|nearer the (?:floor|ground)|"
     r"down low|less high|not so high|further down|farther down|lower altitude|lose altitude|"
     r"away from the ceiling", "height", -1, "cmp"),
    (r"lower", "height", -1, "cmp"),
    (r"(?:hit|hits|hitting|scrape|scrapes|scraping|bump|bumps|bumping|touch|touches|touching|brush|"
     r"brushes|brushing) (?:into |against )?the (?:ceiling|roof)|"
     r"in the rafters|bumping the roof", "height", 1, "gripe"),
    (r"(?:scrap(?:e|es|ing)|skim(?:s|ming)?|hug(?:s|ging)?|drag(?:s|ging)?|brush(?:es|ing)?|"
     r"graz(?:e|es|ing)|touch(?:es|ing)?|bump(?:s|ing)?) (?:along |into )?the "
     r"(?:floor|ground)|crawling on the (?:floor|ground)|earthbound|grounded|at ankle height|"
     r"(?:knee|ankle|shin|waist|foot) (?:height|level|high)|barely off the (?:floor|ground)|(?:see|watch) them over (?:\w+(?:'s)? ){0,2}heads|sits? on the (?:floor|ground)|sitting on the (?:floor|ground)",
     "height", -1, "gripe"),
    (r"high up|way up|far up|up there|(?:up )?(?:by|near|at|in|among) the (?:lights|rig|rafters|lighting)|high|tall|near the ceiling|close to the ceiling|at the ceiling|up at the ceiling",
     "height", 1, "state"),
    (r"low|near the (?:floor|ground)|close to the (?:floor|ground)|(?:on|at) the (?:floor|ground)|"
     r"down on the (?:floor|ground)|ground level|floor level", "height", -1, "state"),
    # spread
    (r"wider|widen|broader|spread (?:them |it |the drones |the swarm |everything )?out|spread apart|"
     r"further apart|farther apart|more apart|more spaced(?: out)?|space (?:them |it |the drones )?out|"
     r"more space|more room|more distance|open (?:it |them )?up|expand|looser|loosen|fan out|"
     r"broaden|stretch (?:it |them |the drones |the formation |the swarm )?out|enlarge the (?:formation|shape)s?|"
     r"(?:wider|larger|bigger|broader) across|use the whole (?:room|space|stage)|fill the (?:room|space|stage)|bigger formation|larger formation|"
     r"bigger circle|larger circle|wider circle|less cramped|less crowded|less bunched|less tight",
     "spread", 1, "cmp"),
    (r"tighter|tighten|narrower|closer together|close together|closer to each other|nearer each other|"
     r"more compact|compact|squeeze|gather (?:together|closer|in)?|huddle|denser|condense|contract|"
     r"pull (?:them |it |the drones )?in|bring (?:them |the drones )?together|draw (?:them |the drones )?in|"
     r"smaller formation|smaller circle|tighter circle|less spread|less scattered|not so spread|"
     r"not so far apart|less far apart|bunch up|cluster|bring (?:them|the drones|it) closer(?! to)",
     "spread", -1, "cmp"),
    (r"scattered|sparse|too much space|all over the room|thin(?:ly)? spread|far from each other|"
     r"lost in the room|disconnected|isolated|(?:far|away) from (?:one another|each other)", "spread", 1, "gripe"),
    (r"cramped|crowded|bunched(?: up)?|clumped|squished|squashed|crammed|jammed|on top of each other|"
     r"claustrophobic|no room|squeezed|bumping into each other|packed (?:in|together)", "spread", -1, "gripe"),
    (r"wide|spread out|far apart|spaced out", "spread", 1, "state"),
    (r"tight|packed|narrow|huddled|clustered|close", "spread", -1, "state"),
    # circling
    (r"more (?:circles|circling|spinning|spins|rotation|rotations|rotating|turning|turns|twirls|twirling|"
     r"swirls|swirling|orbits|orbiting|loops|revolutions|whirling|pirouettes)|keep (?:it )?spinning|"
     r"spin more|turn more|rotate more|circle more|round and round more|^(?:please )?go round and round|"
     r"add (?:some )?(?:spins|circles|rotation|turns|swirls)", "circling", 1, "cmp"),
    (r"(?:less|fewer|no|without|stop(?: the)?|reduce(?: the)?|cut(?: the| down on| back on)?|"
     r"not so much|drop the|lose the|ditch the|skip the|minimi[sz]e(?: the)?|avoid(?: the)?|"
     r"get rid of(?: the)?|enough(?: with the)?|too much|too many|cut out(?: the)?|no more|"
     r"tone down the|dial back the|not as much|quit)"
     r" (?:\w+ )?(?:circles|circling|spinning|spins|rotation|rotations|rotating|turning|turns|twirls|"
     r"twirling|swirls|swirling|orbits|orbiting|loops|looping|revolutions|whirling|going round|"
     r"going around|round and round)"
     r"|straight(?:er)? (?:lines?|moves|motions?|paths?|movements?)|straighter|more straight|in straight paths|straight paths|linear|"
     r"spin less|turn less|rotate less|circle less|don't spin|not spin|stop spinning|stop turning|"
     r"stop circling|stop rotating", "circling", -1, "cmp"),
    (r"dizzy|dizzying|spinny|go(?:es|ing)? round and round|round and round|going in circles|"
     r"merry go round|carousel|makes me seasick|nauseous", "circling", 1, "gripe"),
    # variety
    (r"repetitive|monotonous|boring|samey|predictable|the same thing|same thing over and over|"
     r"over and over|again and again|same old|one trick|stale|tedious|same figure|nothing new|"
     r"gets old|one note|(?:all|look|looks) alike|too similar|all the same", "variety", -1, "gripe"),
    (r"chaotic|busy|messy|random|erratic|all over the place|jumpy|cluttered|confusing|incoherent|"
     r"restless|frenetic|scattershot|too much happening|too many different", "variety", 1, "gripe"),
    (r"more variety|more varied|more variation|more diverse|more different|vary (?:it|them|the moves)?|"
     r"mix (?:it |things )?up|switch (?:it |things )?up|shake (?:it |things )?up|change (?:it |things )?up|"
     r"different moves|different motions|different figures|new moves|other moves|more moves|"
     r"less repetitive|less repetition|not so repetitive|less predictable|less monotonous|less samey|"
     r"surprise me|keep changing|more kinds of", "variety", 1, "cmp"),
    (r"less variety|fewer different|more consistent|more uniform|simpler|more repetitive|repeat(?:ing|s)?|"
     r"(?:stick|keep|stay) (?:to|with) (?:one|the same|a single|a couple|a few|two|three)|streamline|(?:use|keep|repeat) the same move|the same move throughout|"
     r"one move|keep it simple|fewer moves|the same move|"
     r"less chaotic|less busy|less random|less messy|less erratic|calmer choreography|more coherent|"
     r"less all over the place|not so chaotic|not so busy|fewer changes|less changing|"
     r"single motif|one motif|recurring|consistent|simplify|simplified|less going on|not so much going on",
     "variety", -1, "cmp"),
    # amplitude
    (r"bigger|larger|grander|bolder|more dramatic|more sweeping|more expansive|exaggerate|go big|"
     r"more pronounced|more visible|more obvious|more extreme|more movement|move more|larger moves|"
     r"bigger moves|bigger motions|bigger gestures|more range|more travel|further moves|"
     r"more noticeable|less subtle|less timid|more ambitious", "amplitude", 1, "cmp"),
    (r"smaller|subtler|more subtle|more restrained|more modest|less dramatic|less movement|move less|"
     r"smaller moves|smaller motions|tinier|less wild|less extreme|more understated|rein (?:it )?in|"
     r"less sweeping|less travel|not so big|more contained|gentle(?:r)? moves|smaller gestures|"
     r"less over the top|less ambitious", "amplitude", -1, "cmp"),
    (r"over the top|too much movement|overblown|overdone|exaggerated", "amplitude", 1, "gripe"),
    (r"timid|barely mov(?:e|es|ing)|hard to see|hardly mov(?:e|es|ing)|underwhelming|meek|puny|"
     r"too little movement|not much movement|can barely see|invisible|not visible", "amplitude", -1, "gripe"),
    (r"big|large|huge|enormous|giant|massive|sweeping|dramatic|extreme", "amplitude", 1, "state"),
    (r"small|tiny|subtle|minimal", "amplitude", -1, "state"),
]

_ENERGY_LEXICON: list[tuple[str, float]] = [
    (r"hold(?:ing)? still|stand(?:ing)? still|stay(?:ing)? still|motionless|frozen|freeze|"
     r"hover(?:ing)? in place|not moving|stationary", LEVELS["still"]),
    (r"explosive|explode|explosion|intense|wild|frantic|furious|fierce|powerful|epic|thrilling|"
     r"crazy|high energy|high-energy|climax|climactic|peak|ecstatic|aggressive|maximal|maximum energy|"
     r"full energy|all out|all-out|go wild|electrifying|fiery|bombastic|fast|rapid|quick|thunderous|"
     r"frenetic|frenzied|triumphant|exciting|punchy|roaring|raging|blazing|euphoric|rousing|hard hitting|"
     r"insane|go crazy|ferocious|turbulent|stormy|storming|heroic|"
     r"anthemic|soaring|pounding|thumping|banging|big finish|grand finale|spectacular|dazzling", LEVELS["explosive"]),
    (r"lively|upbeat|energetic|bouncy|dynamic|playful|bright|spirited|vibrant|peppy|brisk|"
     r"build(?:s|ing)? up|build(?:s|ing)?|crescendo|rising|growing|driving|danceable|groovy|cheerful|"
     r"happy|joyful|joyous|fun|funky|jazzy|bubbly|sparkl(?:y|ing)|jaunty|perky|sprightly|chirpy|zesty|"
     r"festive|celebratory|exuberant|animated|vivid|catchy|springy",
     LEVELS["lively"]),
    (r"moderate|steady|medium|flowing|smooth|relaxed pace|easygoing|easy going|cruising|swaying|"
     r"majestic|stately|elegant|measured|regal|noble|mid tempo|midtempo|walking pace|confident",
     LEVELS["moderate"]),
    (r"calm|peaceful|serene|tranquil|gentle|soft|quiet|floating|float|dreamy|relaxed|mellow|slow|"
     r"still|meditative|soothing|delicate|hushed|placid|lazy|sleepy|ambient|graceful|drifting|drift|"
     r"relaxing|tender|romantic|melancholic|melancholy|sad|wistful|pensive|reflective|contemplative|"
     r"hypnotic|ethereal|airy|lullaby|intimate|subdued|low key|restful|sombre|somber|solemn|nostalgic|"
     r"lyrical|velvety|silky|feathery|weightless|hazy|misty|glowing|warm|sweet|lilting",
     LEVELS["calm"]),
]

#: What "spin", "turn" and "rotate" name (a first design has no circling share to change).
CIRCLING_MOTIONS = ("rotate",)
#: Named motions and formations -> the primitives that show them.
_MOTION_LEXICON: list[tuple[str, tuple[str, ...]]] = [
    (r"spiral(?:s|ing|ling|led)?", ("spiral", "spiral_speed")),
    (r"heli(?:x|xes|ces|cal)|corkscrews?|stair(?:case)?s?", ("helix",)),
    (r"twisters?|tornado(?:es|s)?|vortex(?:es)?|vortices|whirlwinds?|cyclones?", ("twister",)),
    (r"waves?|waving|ripples?|rippling|undulat(?:e|es|ing|ion)|drum skin|mexican wave", ("wave",)),
    (r"zig ?zags?|zig ?zagging|swings?|swinging|sway(?:s|ing)?", ("zig_zag",)),
    (r"turns?|turning|spins?|spinning|rotat(?:e|es|ing|ion|ions)|twirls?|twirling|pirouettes?|"
     r"revolv(?:e|es|ing)|orbit(?:s|ing)?", CIRCLING_MOTIONS),
    # \s+: a size word before the shape ("a big circle") is read as a change and blanked out
    (r"(?:a|one|the|into|big|wide|large|small|tight|single|round)\s+(?:\w+\s+)?(?:circle|ring)(?: formation)?|"
     r"circle formation|ring formation|circular formation|form a circle|in a ring", ("form_circle",)),
    (r"stars?(?: shape| formation)?", ("form_star",)),
    (r"cones?|pyramids?|funnel shape", ("form_cone",)),
    (r"(?:a|one|the|into|single|straight|in)\s+(?:\w+\s+)?(?:line|row)(?: formation)?|line formation|"
     r"row formation|lined up|line up", ("form_line",)),
    (r"grids?|checkerboard|matrix|square formation", ("form_grid",)),
    (r"layers?|layered|stacked|stacks?|tiers?|levels of drones", ("form_layers",)),
    (r"spheres?|globes?|balls?|orbs?", ("form_sphere",)),
    (r"hold(?:ing)?(?: still)?|hover(?:ing)?|pause|freeze|stand(?:ing)? still|stay(?:ing)? still|"
     r"motionless|stationary", ("hold",)),
    (r"climb(?:s|ing)?|rise|rising|ascen(?:d|ding|t)|lift ?off|go(?:ing)? up", ("move_z",)),
]

_NEGATORS = {"no", "not", "never", "without", "stop", "avoid", "skip", "less", "fewer", "drop",
             "lose", "ditch", "remove", "instead", "nothing", "none", "cut", "quit", "nor", "enough",
             "neither", "minus", "forget", "lose", "stopping", "omit", "exclude"}
_COMPLAINT = {"too", "so", "overly", "way", "kinda", "is", "are", "was", "were", "looks", "look",
              "feels", "feel", "seems", "seem", "it's", "its", "they're", "getting", "awfully",
              "terribly", "such", "excessively", "ridiculously", "bit", "rather"}
_INSTRUCT = {"make", "be", "go", "fly", "keep", "stay", "move", "want", "should", "more", "let",
             "please", "need", "with", "start", "end", "finish", "begin", "open", "close", "get",
             "have", "like", "try", "dance", "do"}

# --- scopes ---------------------------------------------------------------------------------
_TIME = r"(\d+(?::\d{1,2})?(?:\.\d+)?)\s*(?:s|sec|secs|seconds?|min|mins|minutes?)?"
_SCOPE_LEXICON: list[tuple[str, str]] = [
    (r"(?:the )?whole (?:show|song|thing|piece|routine|dance|performance)|everything|everywhere|"
     r"throughout|all the time|the entire (?:show|song|thing)|overall|all of it|the full show|"
     r"from start to finish|all parts|every part|all sections|across the board|in general|globally",
     "all"),
    (r"(?:the )?choruse?s?|refrains?|the hook|the drop|the loud (?:part|parts|bits|bit|sections?)|"
     r"the loudest (?:part|parts|bits|section)|the big (?:part|moment)|the climax", "chorus"),
    (r"(?:the )?(first|front|second|last|latter|back) half", "half"),
    (r"verses?", "verse"),
    (r"bridge|breakdown", "bridge"),
    (r"the quiet (?:part|parts|bits|bit|sections?)|the soft (?:parts|bits)|the calm (?:parts|bits)",
     "quiet"),
    (r"openings?|intro(?:duction)?|beginning|(?:the )?start(?! with)|start(?:s|ing)? (?:with|off|out)|"
     r"first (?:part|section|bit|minute)|to begin(?: with)?|at first|begin(?:s|ning)? with|"
     r"open(?:s)? with|early on|first few (?:bars|beats)|opening section|kick off|kicks off", "opening"),
    (r"endings?|outro|finale|finish(?:es)?(?: with)?|last (?:part|section|bit|minute)|final "
     r"(?:part|section|bit|moments?|bars?)|at the end|the end|end(?:s)? with|to end|to finish|"
     r"conclusion|coda|closing|close with|wrap up|towards the end|toward the end|in the end|"
     r"end(?:s)? (?:in|on|up)",
     "ending"),
    (r"middle(?: part| section| bit)?|midsection|halfway|mid section|centre part|center part",
     "middle"),
    (r"section ([a-h]|\d+)\b|part (\d+|[a-h])\b", "named"),
    (r"(?:after|from|past|starting at|beyond|since|later than) " + _TIME, "after"),
    (r"(?:before|until|till|up to|by|earlier than) " + _TIME, "before"),
    (r"between " + _TIME + r" and " + _TIME, "between"),
    (r"(?:the )?first " + _TIME, "first"),
    (r"(?:the )?last " + _TIME, "last"),
]

_SPEED_NUMBER = re.compile(r"(\d+(?:\.\d+)?)\s*(m/s|mps|meters? per second|metres? per second|"
                           r"km/h|kph|kmh|mph)")
_HEIGHT_NUMBER = re.compile(r"(\d+(?:\.\d+)?)\s*(cm|m|meters?|metres?)\s*(?:high|up|above|tall|off the "
                            r"(?:floor|ground)|of altitude|altitude|height)")
_HEIGHT_AT = re.compile(r"(?:height|altitude) of (\d+(?:\.\d+)?)\s*(cm|m|meters?|metres?)\b")

_ENGLISH = {"the", "a", "an", "and", "or", "in", "on", "at", "to", "of", "with", "it", "is", "be",
            "make", "more", "less", "please", "drones", "drone", "show", "song", "music", "part",
            "i", "want", "should", "can", "this", "that", "them", "they", "for", "like", "then",
            "too", "so", "not", "no", "some", "design", "fly", "dance", "move", "motion", "moves",
            "fits", "fit", "my", "me", "let", "do", "end", "start", "all", "everything", "little",
            "bit", "way", "lot", "very", "just", "much", "go", "keep", "stay", "but", "now"}


@dataclasses.dataclass(frozen=True)
class ScopeSpec:
    """Where a wish applies, as the words say it: ``kind`` (all, chorus, verse, bridge, quiet,
    opening, ending, middle, named, half, after, before, between, first, last), ``name`` (a
    section letter or number; "first" or "second" half) and ``seconds`` (time bounds), plus the
    words."""

    kind: str = "all"
    name: str = ""
    seconds: tuple[float, ...] = ()
    words: str = ""


@dataclasses.dataclass(frozen=True)
class Intent:
    """One wish read from the words.

    ``kind``: ``change`` (``measure`` moves in ``direction`` ±1), ``energy`` (``level`` in
    [0, 1]), ``want`` / ``avoid`` (``primitives``), ``limit`` (``measure`` = speed or height
    asked as ``value`` in SI units).
    """

    kind: str
    scope: ScopeSpec
    words: str
    measure: str = ""
    direction: int = 0
    level: float = 0.0
    primitives: tuple[str, ...] = ()
    value: float = 0.0


@dataclasses.dataclass(frozen=True)
class Reading:
    """What :func:`read_request` read: the intents, and whether the words could be read at
    all (``readable`` False: empty, gibberish, another language)."""

    text: str
    intents: tuple[Intent, ...]
    readable: bool

    def of(self, kind: str) -> list[Intent]:
        return [i for i in self.intents if i.kind == kind]


def normalise(text: str) -> str:
    """Lower case, contractions opened, hyphens and odd punctuation as spaces, "first minute"
    as "first 60 s"."""
    text = text.lower().replace("’", "'").replace("n't", " not").replace("-", " ")
    text = re.sub(r"[\"“”()\[\]{}*_]", " ", text)
    text = re.sub(r"\b(first|last) minute\b", r"\1 60 s", text)
    return re.sub(r"\s+", " ", text).strip()


def _sentences(text: str) -> list[str]:
    return [s.strip() for s in re.split(r"(?<!\d)[.;!?\n]+(?!\d)|\bthen\b|\bbut\b|\bwhile\b|\bwhereas\b",
                                        text) if s.strip()]


def _segments(sentence: str) -> list[str]:
    parts = re.split(r",|(?<!round )(?<!again )(?<!over )\band\b(?! \d)|\balso\b|\bplus\b", sentence)
    return [p.strip() for p in parts if p.strip()]


def _seconds(value: str) -> float:
    if ":" in value:
        minutes, seconds = value.split(":")
        return 60.0 * float(minutes) + float(seconds)
    return float(value)


def _find_scope(segment: str) -> ScopeSpec | None:
    for pattern, kind in _SCOPE_LEXICON:
        match = re.search(r"(?<![\w:])(?:" + pattern + r")(?![\w])", segment)
        if match is None:
            continue
        groups = [g for g in match.groups() if g is not None]
        if kind == "named":
            return ScopeSpec(kind, groups[0].upper(), (), match.group(0))
        if kind == "half":
            return ScopeSpec(kind, "first" if groups[0] in ("first", "front") else "second", (), match.group(0))
        if kind in ("after", "before", "first", "last", "between"):
            values = [_seconds(g) for g in groups]
            if "min" in match.group(0) and ":" not in match.group(0):
                values = [v * 60.0 for v in values]
            return ScopeSpec(kind, "", tuple(values), match.group(0))
        # "calm the verse down": the article goes with the scope's words
        words = match.group(0)
        if not words.startswith("the ") and segment[:match.start()].endswith("the "):
            words = "the " + words
        return ScopeSpec(kind, "", (), words)
    return None


def _mask_span(text: str, span: tuple[int, int]) -> str:
    return text[:span[0]] + " " * (span[1] - span[0]) + text[span[1]:]


def _words_before(text: str, start: int, n: int = 3) -> list[str]:
    return re.findall(r"[\w']+", text[:start])[-n:]


def _words_after(text: str, end: int, n: int = 2) -> list[str]:
    return re.findall(r"[\w']+", text[end:])[:n]


def _changes(segment: str, scope: ScopeSpec) -> tuple[list[Intent], str]:
    """The change intents of one segment, and the segment with their words blanked out."""
    found: list[Intent] = []
    for pattern, measure, polarity, kind in _CHANGE_LEXICON:
        for match in list(re.finditer(r"(?<![\w])(?:" + pattern + r")(?![\w])", segment)):
            if any(i.measure == measure for i in found):  # one reading per measure and segment
                segment = _mask_span(segment, match.span())
                continue
            before = _words_before(segment, match.start())
            after = _words_after(segment, match.end())
            negated = bool(_NEGATORS & set(before[-2:])) or (before[-1:] == ["any"] and "not" in before)
            direction = polarity
            if kind == "gripe":
                # "it drags", "cramped", "less chaotic": a complaint asks for the opposite
                direction = -polarity
            elif kind == "state":
                enough = "enough" in after[:1]
                complaint = bool(_COMPLAINT & set(before)) or enough
                if enough and (("not" in before) or ("never" in before)):
                    direction = polarity  # "not high enough": more of it
                elif complaint and not (_INSTRUCT & set(before[-1:])):
                    direction = -polarity  # "too low", "it is cramped": the opposite
                elif negated:
                    direction = -polarity  # "not so fast", "never low"
            elif before[-1:] and before[-1] in ("too", "so", "overly"):
                direction = -polarity  # "too spread out": a complaint
            elif negated and not match.group(0).endswith(("too much", "so much", "too often")) \
                    and not match.group(0).startswith(("less", "fewer", "no ", "not", "without",
                                                             "stop", "reduce", "cut", "drop", "lose",
                                                             "ditch", "skip", "minim", "avoid", "get rid",
                                                             "enough", "too", "quit", "tone", "dial")):
                direction = -polarity  # "not faster", "don't go higher"
            found.append(Intent("change", scope, match.group(0), measure, direction))
            segment = _mask_span(segment, match.span())
    return found, segment


def _motions(segment: str, scope: ScopeSpec) -> tuple[list[Intent], str]:
    found: list[Intent] = []
    avoid_after = re.search(r"\binstead of\b|\brather than\b|\bnot\b|\bno\b|\bwithout\b|\bavoid\b|"
                            r"\bstop\b|\bskip\b|\bdrop\b|\bremove\b|\bditch\b|\bless\b|\bfewer\b|\bnever\b|"
                            r"\bget rid of\b|\bnone\b|\benough\b|\bquit\b|\bforget\b|\bleave out\b|\bleave off\b|"
                            r"\btake out\b|\bcut out\b|\bomit\b|\bexclude\b", segment)
    for pattern, primitives in _MOTION_LEXICON:
        for match in list(re.finditer(r"(?<![\w])(?:" + pattern + r")(?![\w])", segment)):
            before = _words_before(segment, match.start(), 4)
            negated = bool(_NEGATORS & set(before)) or (
                avoid_after is not None and avoid_after.start() < match.start()
                and not re.search(r"\b(?:but|with|use|do|try|want|add)\b", segment[avoid_after.end():match.start()]))
            found.append(Intent("avoid" if negated else "want", scope, match.group(0), primitives=primitives))
            segment = _mask_span(segment, match.span())
    return found, segment


def _energy(segment: str, scope: ScopeSpec) -> list[Intent]:
    for pattern, level in _ENERGY_LEXICON:
        match = re.search(r"(?<![\w])(?:" + pattern + r")(?![\w])", segment)
        if match is not None:
            before = _words_before(segment, match.start())
            if _NEGATORS & set(before[-2:]) or _COMPLAINT & set(before[-1:]):
                # "not calm", "too fast": towards the other end
                level = LEVELS["lively"] if level < 0.5 else LEVELS["calm"] + 0.15
            return [Intent("energy", scope, match.group(0), level=level)]
    return []


def _limits(segment: str, scope: ScopeSpec) -> list[Intent]:
    out = []
    for match in _SPEED_NUMBER.finditer(segment):
        value, unit = float(match.group(1)), match.group(2)
        factor = 1 / 3.6 if unit in ("km/h", "kph", "kmh") else 0.44704 if unit == "mph" else 1.0
        out.append(Intent("limit", scope, match.group(0), "speed", value=value * factor))
    for match in [*_HEIGHT_NUMBER.finditer(segment), *_HEIGHT_AT.finditer(segment)]:
        value, unit = float(match.group(1)), match.group(2)
        out.append(Intent("limit", scope, match.group(0), "height", value=value / 100 if unit == "cm" else value))
    return out


def readable(text: str) -> bool:
    """Whether the words look like English the lexicon can read (not empty, not gibberish,
    not another language)."""
    words = re.findall(r"[a-z']+", normalise(text))
    if not words:
        return False
    known = sum(w in _ENGLISH for w in words)
    return known >= 1 and known / len(words) >= 0.12


def read_request(text: str) -> Reading:
    """Read a request into intents (see the module docstring). Song-independent and pure."""
    clean = normalise(text or "")
    intents: list[Intent] = []
    for sentence in _sentences(clean):
        segments = _segments(sentence)
        scopes = [_find_scope(s) for s in segments]
        for k, segment in enumerate(segments):
            scope = scopes[k] or next((scopes[j] for j in range(k - 1, -1, -1) if scopes[j]), None) \
                or next((scopes[j] for j in range(k + 1, len(segments)) if scopes[j]), None) or ScopeSpec()
            rest = segment
            if scopes[k] is not None:
                rest = re.sub(r"\s+", " ", rest.replace(scopes[k].words, " "))
            intents += _limits(rest, scope)
            rest = _SPEED_NUMBER.sub(" ", _HEIGHT_NUMBER.sub(" ", _HEIGHT_AT.sub(" ", rest)))
            energy = _energy(rest, scope)
            # "high energy" is a level, not a height
            changes, rest = _changes(re.sub(r"\bhigh(?= energy| intensity| tempo)", " ", rest), scope)
            motions, _ = _motions(rest, scope)
            intents += changes + motions + energy
    return Reading(text or "", tuple(intents), bool(intents) or readable(text or ""))


def holds(reading: Reading, kind: str, measure: str = "", direction: int = 0, primitive: str = "",
          scope: str = "", level: float | None = None) -> bool:
    """Whether ``reading`` holds the intent described (and, for a change, not its opposite):
    what a paraphrase set checks."""
    found = [i for i in reading.intents if i.kind == kind and (not scope or i.scope.kind == scope)]
    if kind == "change":
        if measure:
            same = [i for i in found if i.measure == measure]
            return any(i.direction == direction for i in same) and not any(i.direction == -direction for i in same)
        return bool(found)
    if kind in ("want", "avoid"):
        return any(primitive in i.primitives for i in found)
    if kind == "energy":
        return any(level is None or abs(i.level - level) <= 0.2 for i in found)
    return bool(found)


# --- the brief: intents resolved against the song's parts ------------------------------------
#: What a change must reach to count (the asked thresholds), per measure: (kind, up, down).
#: "ratio": after ≥ up × before (or ≤ down ×); "delta": after ≥ before + up (or ≤ before − down);
#: "count": distinct primitives in the scope, +1 / −1.
THRESHOLDS = {"speed": ("ratio", 1.15, 1 / 1.15), "height": ("delta", 0.2, 0.2),
              "spread": ("ratio", 1.2, 1 / 1.2), "circling": ("ratio", 1 / 0.7, 0.7),
              "amplitude": ("ratio", 1.2, 1 / 1.2), "variety": ("count", 1, 1)}
#: Options are chosen with this much margin beyond the asked threshold, so that the rendered
#: design (joined to its neighbours) still clears it.
MARGIN = {"ratio": 1.15, "delta": 0.1}
MEASURE_OF = {"speed": "mean_speed", "height": "mean_height", "spread": "spread", "circling": "circling",
              "amplitude": "amplitude"}
#: A part that hardly moves counts as this fast when asked to go faster/slower, m/s.
SPEED_FLOOR = 0.05
#: Circling share that counts as "circling" when asked for more of it from none.
CIRCLING_FLOOR = 0.15


#: Energy where the target speed starts to rise, and the share of the top speed it reaches at
#: energy 1 (besides a 2 % floor).
_ENERGY_FLOOR, _TOP_SHARE = 0.1, 0.36


def target_speed(level: float, v_max: float) -> float:
    """The mean speed (m/s) of an energy level in [0, 1]: 0 holds still, 1 about 0.38× the top
    speed. A smoothstep: steep in the middle, so that a lively song (energy ~0.67) flies more
    than twice as fast as a slow one (~0.40), and flat at the top, where a part of a few
    seconds has few options fast enough (an eased motion peaks at ~1.9× its mean), so that the
    loudest parts still get what they ask."""
    if level <= 0:
        return 0.0
    x = float(np.clip((level - _ENERGY_FLOOR) / (1.0 - _ENERGY_FLOOR), 0.0, 1.0))
    return float(v_max * (0.02 + _TOP_SHARE * x * x * (3.0 - 2.0 * x)))


def energy_of_speed(speed: np.ndarray, v_max: float) -> np.ndarray:
    """The energy level whose :func:`target_speed` is ``speed`` (m/s, any shape): the inverse of
    the smoothstep, within the levels that move (speeds outside its range go to its ends)."""
    levels = np.linspace(_ENERGY_FLOOR, 1.0, 1001)
    speeds = np.array([target_speed(level, v_max) for level in levels])
    return np.interp(np.asarray(speed, dtype=float), speeds, levels)


def music_energy(analysis: Any, spans: Sequence[tuple[int, int]], v_max: float) -> np.ndarray:
    """The music's default energy of each part, in [0, 1]: the level whose target speed is the
    song's (:func:`swarmgpt.music.energy.song_energy`) times the part's loudness pace
    (:func:`swarmgpt.music.energy.span_pace`), so the parts' target speeds stand in the ratio
    of their RMS amplitudes.

    Args:
        spans: (start beat, end beat) per part.

    Returns:
        shape (P,).
    """
    from swarmgpt.music.energy import song_energy, span_pace

    song_speed = target_speed(song_energy(analysis), v_max)
    return energy_of_speed(song_speed * span_pace(analysis, spans), v_max)


def speed_band(level: float, v_max: float) -> tuple[float, float]:
    """The mean speeds (m/s) that count as ``level``."""
    if level <= 0.02:
        return 0.0, 0.15
    centre = target_speed(level, v_max)
    # calm may be still; anything livelier must move
    return (0.0 if level <= LEVELS["calm"] + 0.05 else 0.7 * centre), min(1.4 * centre, v_max)


@dataclasses.dataclass(frozen=True)
class Goal:
    """What one part must satisfy.

    Attributes:
        energy: level in [0, 1]; ``energy_words``: the words that set it ("" = the music).
        want: groups of primitives, one of each group should appear (in order).
        avoid: primitives that must not appear.
        changes: {measure: ±1} relative to the part's current version (refinements).
        in_scope: whether the words name this part at all (a refinement leaves the others).
    """

    energy: float
    energy_words: str = ""
    want: tuple[tuple[str, ...], ...] = ()
    avoid: frozenset[str] = frozenset()
    changes: tuple[tuple[str, int], ...] = ()
    in_scope: bool = True


@dataclasses.dataclass(frozen=True)
class Target:
    """One line of the report: what was asked over which parts, checked on the design."""

    name: str  # energy, motion, avoid, a change measure, limit
    parts: tuple[int, ...]
    intent: Intent
    words: str  # the intent's words, joined with those of equal intents ("calm, floating")

    def __getattr__(self, field: str) -> Any:  # measure, direction, level, primitives, value
        return getattr(self.intent, field)

    @property
    def scope_words(self) -> str:
        return self.intent.scope.words

    def same(self, other: "Target") -> bool:
        """Whether two targets ask the same of the same parts (whatever their words)."""
        a, b = self.intent, other.intent
        return (self.name, self.parts, a.measure, a.direction, a.level, a.primitives, a.value) == \
            (other.name, other.parts, b.measure, b.direction, b.level, b.primitives, b.value)


@dataclasses.dataclass(frozen=True)
class Brief:
    """The request as targets over the song's parts.

    Attributes:
        request, reading: the words and what :func:`read_request` read.
        spans: (start beat, end beat) per part.
        goals: one :class:`Goal` per part.
        targets: what the report checks.
        notes: what the person should know (a limit, words that could not be read).
        refining: whether this changes a current version.
        music_energy: the music's energy per part, shape (P,).
    """

    request: str
    reading: Reading
    spans: tuple[tuple[int, int], ...]
    goals: tuple[Goal, ...]
    targets: tuple[Target, ...]
    notes: tuple[str, ...]
    refining: bool
    music_energy: np.ndarray

    @property
    def changes_anything(self) -> bool:
        return bool(self.targets) or not self.refining


def _part_times(analysis: Any, spans: Sequence[tuple[int, int]]) -> np.ndarray:
    return np.array([[analysis.beat_times[a], analysis.beat_times[b]] for a, b in spans], dtype=float)


def _overlapping(times: np.ndarray, lo: float, hi: float) -> tuple[int, ...]:
    """Parts at least half inside [lo, hi] s (or the part holding lo when none is)."""
    length = np.maximum(times[:, 1] - times[:, 0], 1e-9)
    inside = (np.minimum(times[:, 1], hi) - np.maximum(times[:, 0], lo)) / length
    hits = tuple(int(k) for k in np.flatnonzero(inside >= 0.5 - 1e-9))
    if hits or lo >= times[-1, 1] or hi <= times[0, 0]:
        return hits
    return (int(np.clip(np.searchsorted(times[:, 0], lo, side="right") - 1, 0, len(times) - 1)),)


def resolve_scope(spec: ScopeSpec, analysis: Any, spans: Sequence[tuple[int, int]],
                  labels: Sequence[str], loudness: np.ndarray) -> tuple[int, ...]:
    """The parts a scope names.

    Args:
        spans: (start beat, end beat) per part; labels: each part's section letter;
        loudness: each part's loudness, dBFS, shape (P,).
    """
    n = len(spans)
    times = _part_times(analysis, spans)
    duration = float(times[-1, 1])
    everything = tuple(range(n))
    loudest = int(np.argmax(loudness))
    chorus = tuple(k for k in everything if labels[k] == labels[loudest] or loudness[k] >= loudness[loudest] - 1.5)
    if spec.kind == "all":
        return everything
    if spec.kind == "chorus":
        return chorus
    if spec.kind == "quiet":
        return tuple(k for k in everything if loudness[k] <= np.median(loudness) and k not in chorus) or (int(np.argmin(loudness)),)
    if spec.kind == "verse":
        first = min(chorus)
        before = [k for k in range(first) if labels[k] != labels[0] or k > 0]
        before = [k for k in before if labels[k] != labels[0]] or before
        return tuple(k for k in everything if before and labels[k] in {labels[b] for b in before} and k not in chorus) or \
            tuple(before) or _overlapping(times, duration / 3, 2 * duration / 3)
    if spec.kind == "bridge":
        between = [k for k in range(min(chorus), max(chorus)) if k not in chorus]
        return tuple(between) or _overlapping(times, duration / 3, 2 * duration / 3)
    if spec.kind == "middle":
        return _overlapping(times, duration / 3, 2 * duration / 3) or (n // 2,)
    if spec.kind in ("opening", "ending"):
        k = 0 if spec.kind == "opening" else n - 1
        run = [k]
        step = 1 if k == 0 else -1
        while 0 <= run[-1] + step < n and labels[run[-1] + step] == labels[k] and \
                abs(times[run[-1] + step, 1 if step > 0 else 0] - times[k, 0 if step > 0 else 1]) <= duration / 4:
            run.append(run[-1] + step)
        return tuple(sorted(run))
    if spec.kind == "named":
        if spec.name.isdigit():
            index = int(spec.name) - 1
            return tuple(k for k in everything if k == index) if 0 <= index < n else ()
        return tuple(k for k in everything if labels[k] == spec.name)
    if spec.kind == "half":
        return _overlapping(times, *((0.0, duration / 2) if spec.name == "first" else (duration / 2, duration)))
    seconds = spec.seconds
    bounds = {"after": lambda: (seconds[0], duration), "before": lambda: (0.0, seconds[0]),
              "between": lambda: (min(seconds), max(seconds)), "first": lambda: (0.0, seconds[0]),
              "last": lambda: (duration - seconds[0], duration)}[spec.kind]()
    return _overlapping(times, *bounds)


def make_brief(request: str, analysis: Any, spans: Sequence[tuple[int, int]], labels: Sequence[str],
               v_max: float, refining: bool, arena_top: float | None = None) -> Brief:
    """Resolve a request against the song's parts (see the module docstring).

    Args:
        spans: (start beat, end beat) per part; labels: each part's section letter.
        v_max: the top speed, m/s (a number asked beyond it is answered with it).
        refining: the request changes a current version (changes are relative to it; parts
            the words do not name stay as they are).
        arena_top: the highest point of the room, m.
    """
    from swarmgpt.music.energy import span_dbfs

    reading = read_request(request)
    spans = tuple((int(a), int(b)) for a, b in spans)
    n = len(spans)
    music = music_energy(analysis, spans, v_max)
    loudness = span_dbfs(analysis, spans)
    energy = list(music)
    energy_words = [""] * n
    want: list[list[tuple[str, ...]]] = [[] for _ in range(n)]
    avoid: list[set[str]] = [set() for _ in range(n)]
    changes: list[dict[str, int]] = [{} for _ in range(n)]
    named = [False] * n
    targets: list[Target] = []
    notes: list[str] = []
    if not reading.readable:
        shown = request.strip()[:60] or "(empty)"
        notes.append(f"could not read the request {shown!r} (no words this designer knows): "
                     "the music alone sets the design")
    def add(target: Target) -> None:
        """A target, or its words joined to an equal one ("calm, floating opening")."""
        for k, other in enumerate(targets):
            if other.same(target):
                targets[k] = dataclasses.replace(other, words=f"{other.words}, {target.words}")
                return
        targets.append(target)

    for intent in reading.intents:
        parts = resolve_scope(intent.scope, analysis, spans, labels, loudness)
        if not parts:
            notes.append(f"{intent.scope.words!r} names no part of this {analysis.duration:.0f} s song: "
                         f"{intent.words!r} is left out")
            continue
        for k in parts:
            named[k] = True
        if intent.kind == "energy" and not refining:
            for k in parts:
                energy[k], energy_words[k] = intent.level, intent.words
            add(Target("energy", parts, intent, intent.words))
        elif intent.kind == "energy":  # a refinement: calmer/livelier than now
            direction = -1 if intent.level < 0.5 else 1
            if not any(t.name == "speed" and set(t.parts) & set(parts) for t in targets):
                for k in parts:
                    changes[k].setdefault("speed", direction)
                add(Target("speed", parts, dataclasses.replace(intent, kind="change", measure="speed", direction=direction), intent.words))
        elif intent.kind in ("want", "avoid"):
            for k in parts:
                if intent.kind == "want" and intent.primitives not in want[k]:
                    want[k].append(intent.primitives)
                if intent.kind == "avoid":
                    avoid[k].update(intent.primitives)
            add(Target("motion" if intent.kind == "want" else "avoid", parts, intent, intent.words))
        elif intent.kind == "change" and refining:
            for k in parts:
                changes[k][intent.measure] = intent.direction
            add(Target(intent.measure, parts, intent, intent.words))
        elif intent.kind == "change" and intent.measure == "circling":  # "let them spin" in a first design
            for k in parts:
                if intent.direction > 0 and CIRCLING_MOTIONS not in want[k]:
                    want[k].append(CIRCLING_MOTIONS)
                if intent.direction < 0:
                    avoid[k].update(CIRCLING_MOTIONS)
            add(Target("motion" if intent.direction > 0 else "avoid", parts,
                       dataclasses.replace(intent, kind="want" if intent.direction > 0 else "avoid",
                                           primitives=CIRCLING_MOTIONS), intent.words))
        elif intent.kind == "change" and intent.measure == "speed":  # "fast spirals" in a first design
            level = LEVELS["explosive"] if intent.direction > 0 else LEVELS["calm"]
            for k in parts:
                if not energy_words[k]:
                    energy[k], energy_words[k] = level, intent.words
        elif intent.kind == "limit":
            top = v_max if intent.measure == "speed" else arena_top
            if top is not None and intent.value > top:
                unit = "m/s" if intent.measure == "speed" else "m"
                notes.append(f"asked {intent.value:g} {unit}: beyond the limit of {top:.2f} {unit}; "
                             f"flying at most {top:.2f} {unit}")
            if intent.measure == "speed":
                level = LEVELS["explosive"] if intent.value >= 0.5 * v_max else LEVELS["moderate"]
                for k in parts:
                    if refining:
                        changes[k].setdefault("speed", 1)
                    else:
                        energy[k], energy_words[k] = level, intent.words
            add(Target("limit", parts, dataclasses.replace(intent, value=min(intent.value, top or intent.value)), intent.words))
    if refining:
        for k in range(n):
            # a part the words name only through avoid/want keeps its energy from now
            energy[k] = music[k]
    goals = tuple(Goal(float(energy[k]), energy_words[k], tuple(want[k]), frozenset(avoid[k]),
                       tuple(sorted(changes[k].items())), in_scope=named[k] or not refining)
                  for k in range(n))
    return Brief(request, reading, spans, goals, tuple(targets), tuple(notes), refining, np.asarray(music))
