/**
 * One animated head: the shared model geometry, its own material (rotation uniform) and
 * per-frame FAP coefficients. `setFrame` is the only per-frame call: FAP values in, GPU state out.
 */

import * as THREE from "three";

import { FAP_FRAME_LENGTH, type FapFrame, fapCoefficients, headRotationFromFrame } from "./deform";
import { HeadMaterial } from "./HeadMaterial";
import { buildHeadModel, type HeadModel } from "./model";

export class Head {
  readonly model: HeadModel;
  readonly mesh: THREE.Mesh;
  readonly material: HeadMaterial;
  private coefficients: Float32Array;

  constructor() {
    this.model = buildHeadModel();
    this.material = new HeadMaterial(this.model.pivot);
    this.mesh = new THREE.Mesh(this.model.geometry, this.material);
    this.mesh.frustumCulled = false;
    this.coefficients = new Float32Array(3 * this.model.morphFaps.length);
    this.setFrame(new Float32Array(FAP_FRAME_LENGTH));
  }

  /** Pose the head with one frame of FAP values (index = FAP number). */
  setFrame(frame: FapFrame): void {
    this.material.setCoefficients(fapCoefficients(frame, this.model.morphFaps, this.model.fapu, this.coefficients));
    this.material.setRotation(headRotationFromFrame(frame));
  }

  /** Releases the material; the geometry is shared by every head on the page and kept. */
  dispose(): void {
    this.material.dispose();
  }
}
