import { describe, expect, it } from "vitest";

import { fixed, metricsRows, metricsTableHtml, type StimulusRow } from "../src/studio/segmentPanel";
import { sortUsers } from "../src/studio/users";

const stim = (id: number, condition: string, variant: string, metrics: StimulusRow["metrics"]): StimulusRow => ({
  id,
  condition,
  variant,
  n_frames: 120,
  fps: 30,
  metrics,
  urls: { fap: `/f${id}`, csv: `/c${id}`, audio: `/a${id}` },
});

describe("metricsRows", () => {
  const gt = stim(4, "GROUND_TRUTH", "plain", {
    metrics: { channels: { fap31: { std: 56.2, pearson_r: 1 }, fap48: { std: 10287.3, pearson_r: 0.9999 } }, head_cca: 1 },
  });
  const nop = stim(1, "NO_PROSODY", "plain", { metrics: { channels: { fap31: { std: 0, pearson_r: null } }, head_cca: null } });
  const mine = stim(9, "MYMODEL", "plain", null);
  const gtx = stim(5, "GROUND_TRUTH", "normalized-x1.5", { metrics: { channels: {}, head_cca: 1 } });

  it("orders rows as the thesis (then uploads) and keeps missing figures as null", () => {
    const rows = metricsRows([mine, gtx, gt, nop]);
    expect(rows.map((r) => `${r.condition}/${r.variant}`)).toEqual(["NO_PROSODY/plain", "GROUND_TRUTH/normalized-x1.5", "GROUND_TRUTH/plain", "MYMODEL/plain"]);
    expect(rows[2].cells.map((c) => c.fap)).toEqual([31, 32, 33, 34, 48, 49, 50]);
    expect(rows[2].cells[0]).toEqual({ fap: 31, std: 56.2, r: 1 });
    expect(rows[2].cells[4]).toEqual({ fap: 48, std: 10287.3, r: 0.9999 });
    expect(rows[2].cells[1]).toEqual({ fap: 32, std: null, r: null });
    expect(rows[0].headCca).toBeNull();
    expect(rows[0].cells[0]).toEqual({ fap: 31, std: 0, r: null });
    expect(rows[3].cells.every((c) => c.std === null && c.r === null)).toBe(true);
  });

  it("renders one table row per stimulus with fixed decimals", () => {
    const html = metricsTableHtml([gt, nop]);
    expect(html.match(/<tr data-stimulus=/g)).toHaveLength(2);
    expect(html).toContain("56.2<br>");
    expect(html).toContain("r 1.00");
    expect(html).toContain("10287.3");
    expect(metricsTableHtml([])).toContain("No stimuli yet");
    expect(fixed(null, 2)).toBe("–");
    expect(fixed(0, 2)).toBe("0.00");
  });
});

describe("sortUsers", () => {
  it("puts active users first, then sorts by email", () => {
    const u = (id: number, email: string, is_active: boolean) => ({ id, email, role: "experimenter" as const, is_active, created_at: "2026-01-01T00:00:00" });
    expect(sortUsers([u(1, "b@x", false), u(2, "c@x", true), u(3, "a@x", true)]).map((x) => x.id)).toEqual([3, 2, 1]);
  });
});
