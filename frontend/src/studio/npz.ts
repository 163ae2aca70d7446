/**
 * Reads the float64 / bool arrays of an uncompressed NumPy .npz (numpy.savez): the capture's
 * speech features (features.npz: f0_hz, energy_db, ...) for the F0 plot.
 */

export class NpzError extends Error {}

function readNpy(bytes: Uint8Array, name: string): Float64Array {
  if (bytes[0] !== 0x93 || String.fromCharCode(...bytes.subarray(1, 6)) !== "NUMPY") {
    throw new NpzError(`${name}: not a .npy array`);
  }
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const major = bytes[6];
  const headerLen = major === 1 ? view.getUint16(8, true) : view.getUint32(8, true);
  const start = major === 1 ? 10 : 12;
  const header = new TextDecoder().decode(bytes.subarray(start, start + headerLen));
  const descr = header.match(/'descr':\s*'([^']+)'/)?.[1];
  const shape = header.match(/'shape':\s*\(([^)]*)\)/)?.[1] ?? "";
  if (/'fortran_order':\s*True/.test(header)) throw new NpzError(`${name}: Fortran order is not supported`);
  const count = shape
    .split(",")
    .map((s) => s.trim())
    .filter(Boolean)
    .reduce((a, b) => a * Number(b), 1);
  const data = start + headerLen;
  const out = new Float64Array(count);
  if (descr === "<f8") for (let i = 0; i < count; i++) out[i] = view.getFloat64(data + 8 * i, true);
  else if (descr === "|b1") for (let i = 0; i < count; i++) out[i] = bytes[data + i];
  else throw new NpzError(`${name}: dtype ${descr} is not supported`);
  return out;
}

/** name (without .npy) -> values, for every float64 or bool array of the archive. */
export function readNpz(buffer: ArrayBuffer): Map<string, Float64Array> {
  const bytes = new Uint8Array(buffer);
  const view = new DataView(buffer);
  const out = new Map<string, Float64Array>();
  let p = 0;
  while (p + 30 <= bytes.length && view.getUint32(p, true) === 0x04034b50) {
    const method = view.getUint16(p + 8, true);
    const flags = view.getUint16(p + 6, true);
    let size = view.getUint32(p + 18, true);
    const nameLen = view.getUint16(p + 26, true);
    const extraLen = view.getUint16(p + 28, true);
    const name = new TextDecoder().decode(bytes.subarray(p + 30, p + 30 + nameLen));
    const dataStart = p + 30 + nameLen + extraLen;
    if (size === 0xffffffff && extraLen >= 20) {
      // zip64 extra field: uncompressed and compressed 64-bit sizes
      size = Number(view.getBigUint64(p + 30 + nameLen + 12, true));
    }
    if (method !== 0 || flags & 0x08) throw new NpzError(`${name}: compressed .npz entries are not supported`);
    if (name.endsWith(".npy")) {
      try {
        out.set(name.slice(0, -4), readNpy(bytes.subarray(dataStart, dataStart + size), name));
      } catch (err) {
        if (!(err instanceof NpzError)) throw err; // other dtypes (the params string) are skipped
      }
    }
    p = dataStart + size;
  }
  if (out.size === 0) throw new NpzError("no arrays found: not an uncompressed .npz file");
  return out;
}
