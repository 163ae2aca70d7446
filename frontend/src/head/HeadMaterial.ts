/**
 * The head's material: three's Phong shading with vertex colours, plus the neck-pivot
 * rotation of FAPs 48-50 applied in the vertex shader after the FAP morph targets.
 *
 * The rotation is blended per vertex by the `headWeight` attribute (1 on the head, falling to
 * 0 down the neck), as linear-blend skinning does, so the neck bends instead of shearing.
 * Nothing is deformed in JavaScript: per frame the CPU sets ~27 morph influences and one
 * 3x3 matrix.
 */

import * as THREE from "three";

export class HeadMaterial extends THREE.MeshPhongMaterial {
  readonly headUniforms = {
    headRotation: { value: new THREE.Matrix3() },
    headPivot: { value: new THREE.Vector3() },
  };

  constructor(pivot: readonly number[]) {
    super({ vertexColors: true, shininess: 18, specular: new THREE.Color(0x1a1512) });
    this.headUniforms.headPivot.value.set(pivot[0], pivot[1], pivot[2]);
    this.onBeforeCompile = (shader) => {
      shader.uniforms.headRotation = this.headUniforms.headRotation;
      shader.uniforms.headPivot = this.headUniforms.headPivot;
      shader.vertexShader = shader.vertexShader
        .replace(
          "#include <common>",
          "#include <common>\nuniform mat3 headRotation;\nuniform vec3 headPivot;\nattribute float headWeight;",
        )
        .replace(
          "#include <morphnormal_vertex>",
          "#include <morphnormal_vertex>\n\tobjectNormal = normalize( mix( objectNormal, headRotation * objectNormal, headWeight ) );",
        )
        .replace(
          "#include <morphtarget_vertex>",
          "#include <morphtarget_vertex>\n\ttransformed = mix( transformed, headPivot + headRotation * ( transformed - headPivot ), headWeight );",
        );
    };
  }

  /** Row-major 3x3 (deform.rotationMatrix) into the uniform. */
  setRotation(rowMajor: readonly number[]): void {
    const m = rowMajor;
    this.headUniforms.headRotation.value.set(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]);
  }

  override customProgramCacheKey(): string {
    return "vispro-head";
  }
}
