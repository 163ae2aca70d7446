/**
 * The head's shader: FAP deformation, the neck-pivot rotation of FAPs 48-50 and lighting,
 * all in the vertex shader.
 *
 * Per vertex, 27 FAP weights (7 vec4 attributes) times 27 per-frame coefficient vectors
 * (value * FAPU / 1024 along the FAP's direction: deform.fapCoefficients) give the
 * displacement: a morph target per FAP, without texture fetches. The rotation is blended by
 * `headWeight` (1 on the head, falling to 0 down the neck), as linear-blend skinning does.
 * Lighting (a hemisphere plus a key and a fill light, neutral) is evaluated per vertex on
 * the dense face mesh, so each pixel costs one interpolated colour: the software WebGL of a
 * headless browser then draws two 480x480 heads at the FAP rate. Nothing is deformed in
 * JavaScript: per frame the CPU uploads 27 vec3 and one mat3.
 */

import * as THREE from "three";

import { WEIGHT_SLOTS } from "./model";

const N_FAPS = 27;

function displacementGlsl(): string {
  const lines: string[] = [];
  for (let k = 0; k < N_FAPS; k++) {
    lines.push(`  p += fapWeights${Math.floor(k / 4)}.${"xyzw"[k % 4]} * fapCoeff[${k}];`);
  }
  return lines.join("\n");
}

const VERTEX = /* glsl */ `
uniform mat3 headRotation;
uniform vec3 headPivot;
uniform vec3 fapCoeff[${N_FAPS}];
uniform vec3 keyDir;
uniform vec3 fillDir;
uniform vec3 keyColor;
uniform vec3 fillColor;
uniform vec3 skyColor;
uniform vec3 groundColor;
attribute vec3 color;
attribute float headWeight;
${Array.from({ length: WEIGHT_SLOTS / 4 }, (_, a) => `attribute vec4 fapWeights${a};`).join("\n")}
varying vec3 vColor;

void main() {
  vec3 p = position;
${displacementGlsl()}
  vec3 rotated = headPivot + headRotation * (p - headPivot);
  p = mix(p, rotated, headWeight);
  vec3 n = normalize(mix(normal, headRotation * normal, headWeight));
  // neutral lighting: sky/ground hemisphere, a soft key from above-left of the viewer,
  // a weak cool fill from the other side (wrapped a little for a softer terminator)
  vec3 light = mix(groundColor, skyColor, 0.5 + 0.5 * n.y);
  light += keyColor * max((dot(n, keyDir) + 0.15) / 1.15, 0.0);
  light += fillColor * max(dot(n, fillDir), 0.0);
  vColor = color * light;
  gl_Position = projectionMatrix * modelViewMatrix * vec4(p, 1.0);
}
`;

const FRAGMENT = /* glsl */ `
varying vec3 vColor;

vec3 linearToSrgb(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

void main() {
  gl_FragColor = vec4(linearToSrgb(vColor), 1.0);
}
`;

export class HeadMaterial extends THREE.ShaderMaterial {
  constructor(pivot: readonly number[]) {
    super({
      vertexShader: VERTEX,
      fragmentShader: FRAGMENT,
      uniforms: {
        headRotation: { value: new THREE.Matrix3() },
        headPivot: { value: new THREE.Vector3(pivot[0], pivot[1], pivot[2]) },
        fapCoeff: { value: Array.from({ length: N_FAPS }, () => new THREE.Vector3()) },
        keyDir: { value: new THREE.Vector3(0.62, 0.5, 0.6).normalize() },
        fillDir: { value: new THREE.Vector3(-0.8, 0.0, 0.45).normalize() },
        keyColor: { value: new THREE.Color(0.8, 0.77, 0.73) },
        fillColor: { value: new THREE.Color(0.12, 0.13, 0.16) },
        skyColor: { value: new THREE.Color(0.34, 0.33, 0.32) },
        groundColor: { value: new THREE.Color(0.1, 0.085, 0.08) },
      },
    });
  }

  /** Row-major 3x3 (deform.rotationMatrix) into the uniform. */
  setRotation(m: readonly number[]): void {
    (this.uniforms.headRotation.value as THREE.Matrix3).set(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
  }

  /** Per-FAP displacement vectors for this frame (deform.fapCoefficients), 3 per FAP. */
  setCoefficients(coeff: Float32Array): void {
    const vs = this.uniforms.fapCoeff.value as THREE.Vector3[];
    for (let k = 0; k < vs.length; k++) vs[k].set(coeff[3 * k], coeff[3 * k + 1], coeff[3 * k + 2]);
  }
}
