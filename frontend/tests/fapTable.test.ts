import { describe, expect, it } from "vitest";

import table from "../src/head/faps.json";
import { ANGLE_UNIT_RAD, DISPLACEMENT_FAPS, FAPU_DIVISOR, HEAD_FAPS } from "../src/head/fapTable";

describe("the TypeScript FAP table agrees with worker/fap/table.py (faps.json)", () => {
  const byNumber = new Map(table.faps.map((f) => [f.number, f]));

  it.each(HEAD_FAPS.map((f) => [f.number, f] as const))("FAP %i: name, unit, direction", (number, def) => {
    const ref = byNumber.get(number)!;
    expect(ref).toBeDefined();
    expect(def.name).toBe(ref.name);
    expect(def.unit).toBe(ref.unit);
    expect(def.positive).toBe(ref.positive);
  });

  it("covers every FAP the pipeline writes", () => {
    const ours = new Set(HEAD_FAPS.map((f) => f.number));
    for (const n of table.vispro_faps) expect(ours.has(n)).toBe(true);
  });

  it("uses the same unit constants", () => {
    expect(FAPU_DIVISOR).toBe(table.fapu_divisor);
    expect(ANGLE_UNIT_RAD).toBe(table.angle_unit_rad);
  });

  it("applies every non-rotation FAP as a displacement", () => {
    expect(DISPLACEMENT_FAPS).not.toContain(48);
    expect(DISPLACEMENT_FAPS).toHaveLength(27);
  });
});
