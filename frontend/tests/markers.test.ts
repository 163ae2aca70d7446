import { describe, expect, it } from "vitest";

import { MARKER_IDS, markerGroup, markerLabel, markersAt, parseTracksCsv, placeLabels, TracksError } from "../src/studio/markers";

// worker/tracking/io.py's layout: one row per frame and marker
const CSV = [
  "frame,time_s,marker,x,y,seen",
  "0,0.000000,nose_tip,320.5,240.25,1",
  "0,0.000000,chin,321.0,300.0,1",
  "1,0.033333,nose_tip,322.0,241.0,0",
  "1,0.033333,chin,323.5,301.5,1",
  "",
].join("\n");

describe("parseTracksCsv", () => {
  it("reads positions and seen flags per frame and marker", () => {
    const t = parseTracksCsv(CSV);
    expect(t.nFrames).toBe(2);
    expect(t.markers).toEqual(["nose_tip", "chin"]);
    expect(markersAt(t, 1)).toEqual([
      { id: "nose_tip", x: 322, y: 241, seen: false },
      { id: "chin", x: 323.5, y: 301.5, seen: true },
    ]);
    expect(markersAt(t, 0)[0]).toEqual({ id: "nose_tip", x: 320.5, y: 240.25, seen: true });
    expect(markersAt(t, 2)).toEqual([]);
    expect(markersAt(t, -1)).toEqual([]);
  });

  it("leaves out a marker that has no row in a frame", () => {
    const t = parseTracksCsv("frame,time_s,marker,x,y,seen\n0,0,chin,1,2,1\n1,0.03,nose_tip,5,6,1\n");
    expect(markersAt(t, 0).map((p) => p.id)).toEqual(["chin"]);
    expect(markersAt(t, 1).map((p) => p.id)).toEqual(["nose_tip"]);
  });

  it("refuses a file without the columns or with a bad frame number", () => {
    expect(() => parseTracksCsv("")).toThrow(TracksError);
    expect(() => parseTracksCsv("frame,marker,x,y\n0,chin,1,2\n")).toThrow(/no "seen" column/);
    expect(() => parseTracksCsv("frame,time_s,marker,x,y,seen\n1.5,0,chin,1,2,1\n")).toThrow(/line 2: bad frame/);
  });
});

describe("marker groups and labels", () => {
  it("gives each of the 17 markers a group of markers.md and a short label", () => {
    const groups = MARKER_IDS.map((id) => markerGroup(id).name);
    expect(groups.filter((g) => g === "head frame")).toHaveLength(4);
    expect(groups.filter((g) => g === "eyebrows")).toHaveLength(4);
    expect(groups.filter((g) => g === "lips")).toHaveLength(4);
    expect(groups).not.toContain("other");
    expect(markerLabel("brow_inner_left")).toBe("brow in L");
    expect(markerLabel("lip_corner_right")).toBe("corner R");
    expect(markerLabel("frame_bottom_left")).toBe("frame BL");
    expect(markerLabel("nose_tip")).toBe("nose tip");
    expect(new Set(MARKER_IDS.map(markerLabel)).size).toBe(17);
  });
});

describe("placeLabels", () => {
  it("labels each side away from the face and keeps labels a line apart", () => {
    const pts = [
      { id: "brow_inner_right", x: 300, y: 100, seen: true },
      { id: "brow_mid_right", x: 280, y: 102, seen: true },
      { id: "brow_inner_left", x: 340, y: 100, seen: true },
      { id: "chin", x: 321, y: 300, seen: true },
    ];
    const placed = placeLabels(pts, { width: 640, height: 480, lineHeight: 13, gap: 9 });
    const by = Object.fromEntries(placed.map((l) => [l.id, l]));
    // the face's centre is x = 310.25: markers left of it are labelled on their left
    expect(by.brow_inner_right).toMatchObject({ align: "right", x: 291 });
    expect(by.brow_mid_right).toMatchObject({ align: "right", x: 271 });
    expect(by.brow_inner_left).toMatchObject({ align: "left", x: 349, text: "brow in L" });
    expect(by.chin.align).toBe("left");
    // same side, 2 px apart in y: the lower label is pushed a full line down
    expect(Math.abs(by.brow_mid_right.y - by.brow_inner_right.y)).toBeGreaterThanOrEqual(13);
  });

  it("keeps labels inside the image", () => {
    const pts = [
      { id: "chin", x: 10, y: 478, seen: true },
      { id: "nose_tip", x: 600, y: 1, seen: true },
    ];
    for (const l of placeLabels(pts, { width: 640, height: 480 })) {
      expect(l.y).toBeLessThanOrEqual(478);
      expect(l.y).toBeGreaterThanOrEqual(13);
    }
  });
});
