// The page's data, decoded from the JSON block that WriteViewerHtml embeds (no three.js here, so
// Node can test it too). Within each image, the points come sorted by confidence, highest first:
// the points above a threshold are a prefix, drawn with a draw range.

export async function decodeBase64(text) {
  if (!text) return new ArrayBuffer(0);
  // Uint8Array.fromBase64 (Chromium 140+, Firefox 133+) is about 25x faster here than fetch() of a
  // data: URL; atob is the fallback.
  if (typeof Uint8Array.fromBase64 === 'function') return Uint8Array.fromBase64(text).buffer;
  if (typeof atob === 'function') {
    const binary = atob(text);
    const bytes = new Uint8Array(binary.length);
    for (let i = 0; i < binary.length; ++i) bytes[i] = binary.charCodeAt(i);
    return bytes.buffer;
  }
  const bytes = Buffer.from(text, 'base64');  // older Node
  return bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
}

// Number of entries > threshold in conf[offset, offset + count), which is sorted descending. The
// comparison is in float32, as the exports' masks (LibTorch's float tensor > scalar).
export function countAbove(conf, offset, count, threshold) {
  threshold = Math.fround(threshold);
  let lo = 0;
  let hi = count;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (conf[offset + mid] > threshold) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

// The slider moves through the confidences' quantiles, so each step hides a similar share of the
// points whatever their range; position 0 shows every point.
export class ThresholdScale {
  constructor(confidences, steps) {
    this.sorted = Float32Array.from(confidences).sort();
    this.steps = steps;
  }
  thresholdAt(position) {
    const n = this.sorted.length;
    if (position <= 0 || n === 0) return -Infinity;
    const k = Math.min(n - 1, Math.floor((position / this.steps) * n));
    return this.sorted[k];
  }
  // The smallest position whose threshold is at least `threshold`.
  positionOf(threshold) {
    const n = this.sorted.length;
    if (n === 0 || !(threshold > -Infinity)) return 0;
    let lo = 0;
    let hi = n;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (this.sorted[mid] < threshold) lo = mid + 1;
      else hi = mid;
    }
    return Math.min(this.steps, Math.ceil((lo / n) * this.steps));
  }
}

// One reconstruction: typed arrays plus the [offset, count) range of each image.
export async function decodeScene(desc) {
  const [xyz, rgb, conf] = await Promise.all([
    decodeBase64(desc.xyz), decodeBase64(desc.rgb), decodeBase64(desc.conf)]);
  const scene = {
    name: desc.name,
    pointsTotal: desc.pointsTotal,
    xyz: new Float32Array(xyz),
    rgb: new Uint8Array(rgb),
    conf: new Float32Array(conf),
    cameras: desc.cameras,
    run: desc.run || {},
    ranges: [],
  };
  let offset = 0;
  for (const count of desc.imageCounts) {
    scene.ranges.push({offset, count});
    offset += count;
  }
  if (scene.conf.length !== offset || scene.xyz.length !== 3 * offset ||
      scene.rgb.length !== 3 * offset) {
    throw new Error(`scene "${desc.name}": the embedded arrays do not match its image counts`);
  }
  scene.mesh = desc.mesh ? await decodeMesh(desc.mesh, desc.name) : null;
  return scene;
}

// A triangle mesh (reconstruct --mesh): vertices, their colours, 3 vertex indices per triangle.
export async function decodeMesh(desc, name = '') {
  const [xyz, rgb, triangles] = await Promise.all([
    decodeBase64(desc.xyz), decodeBase64(desc.rgb), decodeBase64(desc.triangles)]);
  const mesh = {xyz: new Float32Array(xyz), rgb: new Uint8Array(rgb), triangles: new Uint32Array(triangles)};
  const vertices = mesh.xyz.length / 3;
  if (mesh.rgb.length !== mesh.xyz.length || mesh.triangles.length % 3 !== 0 ||
      mesh.triangles.some((t) => t >= vertices)) {
    throw new Error(`scene "${name}": the embedded mesh is inconsistent`);
  }
  return mesh;
}

export async function decodeCloud(desc) {
  const [xyz, rgb] = await Promise.all([decodeBase64(desc.xyz), decodeBase64(desc.rgb)]);
  return {xyz: new Float32Array(xyz), rgb: new Uint8Array(rgb), pointsTotal: desc.pointsTotal};
}

// Rows of [key, value] for the run panel; nested objects become dotted keys.
export function flattenInfo(value, prefix = '', rows = []) {
  if (value !== null && typeof value === 'object' && !Array.isArray(value)) {
    for (const [key, child] of Object.entries(value)) {
      flattenInfo(child, prefix ? `${prefix}.${key}` : key, rows);
    }
  } else if (prefix) {
    rows.push([prefix, formatValue(value)]);
  }
  return rows;
}

// A metric table cell: three decimals keep the columns aligned and narrow.
export function formatMetric(value) {
  if (typeof value !== 'number') return formatValue(value);
  if (!Number.isFinite(value)) return String(value);
  return Math.abs(value) >= 1000 ? value.toExponential(2) : value.toFixed(3);
}

export function formatValue(value) {
  if (typeof value === 'number') {
    if (Number.isInteger(value)) return String(value);
    const a = Math.abs(value);
    return a !== 0 && (a < 1e-3 || a >= 1e6) ? value.toExponential(3) : String(+value.toPrecision(5));
  }
  if (Array.isArray(value)) return value.map(formatValue).join(', ');
  if (value === null || value === undefined) return '';
  return String(value);
}
