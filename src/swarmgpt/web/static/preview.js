// The preview container (swarmgpt.preview/2, see swarmgpt/web/preview.py): a JSON header and
// compact arrays. The server sends it gzip-compressed; the browser undoes that itself.

// Decode an ArrayBuffer into the header plus typed arrays: positions (K·N·3 Float32, m, frame-
// major), colors (K·N·3 Uint8, 0..255) and the per-frame curves (Float32, NaN = nothing to measure).
export function decodePreview(buffer) {
  const bytes = new Uint8Array(buffer);
  if (String.fromCharCode(...bytes.subarray(0, 4)) !== 'SWPV') throw new Error('preview: not a swarmgpt preview');
  const length = new DataView(buffer).getUint32(4, true);
  const header = JSON.parse(new TextDecoder().decode(bytes.subarray(8, 8 + length)));
  const out = { ...header };
  for (const [name, meta] of Object.entries(header.arrays)) {
    const raw = bytes.subarray(meta.offset, meta.offset + meta.bytes);
    if (meta.encoding === 'delta2') out[name] = undoSecondDifferences(raw, meta);
    else if (meta.encoding === 'delta1') out[name] = undoColourSteps(raw, meta);
    else out[name] = new Float32Array(buffer.slice(meta.offset, meta.offset + meta.bytes));
  }
  return out;
}

// int32 second differences along frames, stored as 4 byte planes -> positions in metres.
function undoSecondDifferences(raw, meta) {
  const [frames, drones, axes] = meta.shape, stride = drones * axes, count = frames * stride;
  const p0 = raw.subarray(0, count), p1 = raw.subarray(count, 2 * count);
  const p2 = raw.subarray(2 * count, 3 * count), p3 = raw.subarray(3 * count, 4 * count);
  const out = new Float32Array(count), step = new Float64Array(stride), grid = new Float64Array(stride);
  const { origin, step: metres } = meta;
  for (let k = 0, i = 0; k < frames; k++) {
    for (let j = 0; j < stride; j++, i++) {
      step[j] += p0[i] | (p1[i] << 8) | (p2[i] << 16) | (p3[i] << 24);
      grid[j] += step[j];
      out[i] = origin[j % axes] + grid[j] * metres;
    }
  }
  return out;
}

// uint8 steps along frames, modulo 256 -> colours 0..255.
function undoColourSteps(raw, meta) {
  const [frames, drones, channels] = meta.shape, stride = drones * channels;
  const out = new Uint8Array(frames * stride);
  out.set(raw.subarray(0, stride));
  for (let i = stride; i < out.length; i++) out[i] = (out[i - stride] + raw[i]) & 255;
  return out;
}
