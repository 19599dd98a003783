"""A stand-in for a model in the decision protocol, shared by the choreographer's tests."""

from __future__ import annotations

from swarmgpt.choreo.backends import Completion, ScriptedBackend


class FirstChoiceBackend(ScriptedBackend):
    """Not a language model: answers a decision schema with its first allowed primitive (after
    an optional scripted ``first`` answer), to drive many parts through the loop quickly."""

    def __init__(self, first: str | None = None):
        super().__init__([], model="first-choice")
        self.first = first

    def complete(self, messages, schema=None, *, max_tokens=0, seed=0):
        self.requests.append([dict(m) for m in messages])
        self.schemas.append(schema)
        if self.first is not None and len(self.requests) == 1:
            return Completion(self.first, self.model_name, 0.0)
        return Completion('{"primitive": "%s"}' % schema["properties"]["primitive"]["enum"][0], self.model_name, 0.0)
