/**
 * The MPEG-4 FAPs the browser head implements, with their units and directions.
 *
 * A hand-written view of the one FAP table (worker/fap/table.py). tests/fapTable.test.ts
 * checks every entry against src/head/faps.json, the table's JSON export written by
 * scripts/export_faps.py, so the two cannot disagree silently.
 *
 * Directions are in the head's model frame: x to the subject's left, y up, z out of the face
 * (towards a frontal camera), as in worker/markers.py.
 */

export type FapUnit = "MNS" | "MW" | "ENS" | "ES" | "IRISD" | "AU";
export type Direction = "up" | "down" | "left" | "right" | "forward";

export interface FapDef {
  number: number;
  name: string;
  unit: FapUnit;
  positive: Direction;
}

/** One FAPU value is the neutral-face distance divided by this (MPEG-4). */
export const FAPU_DIVISOR = 1024;
/** Rotation FAPs (48-50) count in this many radians. */
export const ANGLE_UNIT_RAD = 1e-5;

const def = (number: number, name: string, unit: FapUnit, positive: Direction): FapDef => ({
  number,
  name,
  unit,
  positive,
});

/** The FAPs that move the head: jaw and lips (3-13, 51-60), eyebrows (31-36), head (48-50). */
export const HEAD_FAPS: readonly FapDef[] = [
  def(3, "open_jaw", "MNS", "down"),
  def(4, "lower_t_midlip", "MNS", "down"),
  def(5, "raise_b_midlip", "MNS", "up"),
  def(6, "stretch_l_cornerlip", "MW", "left"),
  def(7, "stretch_r_cornerlip", "MW", "right"),
  def(8, "lower_t_lip_lm", "MNS", "down"),
  def(9, "lower_t_lip_rm", "MNS", "down"),
  def(10, "raise_b_lip_lm", "MNS", "up"),
  def(11, "raise_b_lip_rm", "MNS", "up"),
  def(12, "raise_l_cornerlip", "MNS", "up"),
  def(13, "raise_r_cornerlip", "MNS", "up"),
  def(31, "raise_l_i_eyebrow", "ENS", "up"),
  def(32, "raise_r_i_eyebrow", "ENS", "up"),
  def(33, "raise_l_m_eyebrow", "ENS", "up"),
  def(34, "raise_r_m_eyebrow", "ENS", "up"),
  def(35, "raise_l_o_eyebrow", "ENS", "up"),
  def(36, "raise_r_o_eyebrow", "ENS", "up"),
  def(48, "head_pitch", "AU", "down"),
  def(49, "head_yaw", "AU", "left"),
  def(50, "head_roll", "AU", "right"),
  def(51, "lower_t_midlip_o", "MNS", "down"),
  def(52, "raise_b_midlip_o", "MNS", "up"),
  def(53, "stretch_l_cornerlip_o", "MW", "left"),
  def(54, "stretch_r_cornerlip_o", "MW", "right"),
  def(55, "lower_t_lip_lm_o", "MNS", "down"),
  def(56, "lower_t_lip_rm_o", "MNS", "down"),
  def(57, "raise_b_lip_lm_o", "MNS", "up"),
  def(58, "raise_b_lip_rm_o", "MNS", "up"),
  def(59, "raise_l_cornerlip_o", "MNS", "up"),
  def(60, "raise_r_cornerlip_o", "MNS", "up"),
];

export const FAP_BY_NUMBER: ReadonlyMap<number, FapDef> = new Map(
  HEAD_FAPS.map((f) => [f.number, f]),
);

/** The FAPs applied as displacements (morph targets); 48-50 are rotations. */
export const DISPLACEMENT_FAPS: readonly number[] = HEAD_FAPS.filter((f) => f.unit !== "AU").map(
  (f) => f.number,
);

/** Unit vector of a positive value, in the model frame (x = subject's left). */
export function directionVector(direction: Direction): [number, number, number] {
  switch (direction) {
    case "up":
      return [0, 1, 0];
    case "down":
      return [0, -1, 0];
    case "left":
      return [1, 0, 0];
    case "right":
      return [-1, 0, 0];
    case "forward":
      return [0, 0, 1];
  }
}
