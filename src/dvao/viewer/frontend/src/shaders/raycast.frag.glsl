#version 300 es
// Emission-absorption ray casting with the AO term: the model of dvao.render (docs/rendering.md),
// step by step, so that this image matches `dvao render` for the same volume, TF, AO and camera.
precision highp float;
precision highp int;
precision highp sampler3D;

uniform sampler3D uIntensity;   // normalised intensity on the display grid (R16F, linear, clamp)
uniform sampler3D uGradient;    // central-difference gradient per world unit (RGBA16F)
uniform sampler3D uAO;          // AO, 1 = unoccluded, on any grid over the same box (R16F)
uniform sampler2D uLut;         // TF: 4096 RGBA texels laid out 64 x 64, read with texelFetch

uniform vec3 uBox;              // world box B = (X sx, Y sy, Z sz)
uniform vec3 uEye;              // perspective: eye; orthographic: eye of the centre pixel
uniform vec3 uForward, uRight, uUp;
uniform float uTanHalfFov;      // perspective: tan(fov / 2)
uniform float uOrthoHalf;       // orthographic: zoom * r (half height of the view); 0 = perspective
uniform vec2 uSize;             // image width, height in pixels

uniform float uStep;            // sampling distance, world units
uniform float uRefStep;         // opacity correction reference (1 world unit)
uniform float uStartOffset;     // j of the first sample (0.5), unless jittered
uniform bool uJitter;
uniform uint uFrame;            // jitter seed, changes per frame
uniform float uEarlyStop;

uniform bool uShading;
uniform float uAmbient, uDiffuse, uSpecular, uShininess;
uniform float uAOStrength;      // s: AO_s = 1 - s (1 - AO)
uniform bool uAOOnly;           // white material: the picture shows AO_s alone
uniform vec3 uBackground;

uniform bool uClip;             // clipping plane: keep samples with dot(p - c, n) <= d
uniform vec3 uClipNormal;
uniform float uClipOffset;

out vec4 fragColor;

const int TEXELS = 4096;
const int LUT_WIDTH = 64;
const float GRADIENT_EPS = 1e-6;
const int MAX_STEPS = 16384;

vec4 lutTexel(int t) {
  return texelFetch(uLut, ivec2(t % LUT_WIDTH, t / LUT_WIDTH), 0);
}

// Linear read at v (R - 1), clamped: the exact rule of dvao.tf.lookup.
vec4 classify(float v) {
  float pos = clamp(v, 0.0, 1.0) * float(TEXELS - 1);
  int i0 = min(int(pos), TEXELS - 2);
  float frac = pos - float(i0);
  return mix(lutTexel(i0), lutTexel(i0 + 1), frac);
}

float hash(uvec3 v) {  // PCG-style integer hash -> [0, 1)
  v = v * 1664525u + 1013904223u;
  v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
  v ^= v >> 16u;
  v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
  return float(v.x >> 8u) / 16777216.0;
}

void main() {
  // Pixel centre (row 0 at the top in dvao.render; gl_FragCoord.y counts from the bottom).
  float u = (2.0 * gl_FragCoord.x / uSize.x - 1.0) * (uSize.x / uSize.y);
  float v = 2.0 * gl_FragCoord.y / uSize.y - 1.0;
  vec3 origin, dir;
  if (uOrthoHalf > 0.0) {
    dir = uForward;
    origin = uEye + uOrthoHalf * (u * uRight + v * uUp);
  } else {
    origin = uEye;
    dir = normalize(uForward + uTanHalfFov * (u * uRight + v * uUp));
  }

  // Slab test against (0, B).
  vec3 d = dir;
  for (int a = 0; a < 3; a++) {
    if (abs(d[a]) < 1e-12) d[a] = d[a] < 0.0 ? -1e-12 : 1e-12;
  }
  vec3 t0 = (vec3(0.0) - origin) / d;
  vec3 t1 = (uBox - origin) / d;
  vec3 tmin = min(t0, t1), tmax = max(t0, t1);
  float tEntry = max(max(max(tmin.x, tmin.y), tmin.z), 0.0);
  float tExit = min(min(tmax.x, tmax.y), tmax.z);

  vec3 color = vec3(0.0);
  float trans = 1.0;
  if (tExit > tEntry) {
    float j = uJitter ? hash(uvec3(uvec2(gl_FragCoord.xy), uFrame)) : uStartOffset;
    int n = int(max(ceil((tExit - tEntry) / uStep - j), 0.0));
    float ratio = uStep / uRefStep;
    float stopAt = 1.0 - uEarlyStop;
    vec3 view = -dir;
    vec3 centre = 0.5 * uBox;
    for (int k = 0; k < MAX_STEPS; k++) {
      if (k >= n || trans <= stopAt) break;
      vec3 p = origin + (tEntry + (float(k) + j) * uStep) * dir;
      if (uClip && dot(p - centre, uClipNormal) > uClipOffset) continue;
      vec3 tc = p / uBox;  // voxel centres at (i + 0.5) / N: GL's texel centres
      vec4 rgba = classify(texture(uIntensity, tc).r);
      float alpha = ratio == 1.0 ? rgba.a : 1.0 - pow(1.0 - rgba.a, ratio);
      if (alpha <= 0.0) continue;
      float occlusion = clamp(1.0 - texture(uAO, tc).r, 0.0, 1.0);
      float aoS = 1.0 - uAOStrength * occlusion;
      vec3 c;
      if (uAOOnly) {
        c = vec3(aoS);
      } else if (uShading) {
        vec3 g = texture(uGradient, tc).xyz;
        float norm = length(g);
        float lit = 1.0, spec = 0.0;
        if (norm > GRADIENT_EPS) {
          vec3 nrm = -g / norm;
          if (dot(nrm, view) < 0.0) nrm = -nrm;
          float nl = max(dot(nrm, view), 0.0);  // headlight: L = V, so H = V too
          lit = nl;
          spec = pow(nl, uShininess);
        }
        c = clamp(rgba.rgb * (uAmbient * aoS + uDiffuse * lit) + uSpecular * spec, 0.0, 1.0);
      } else {
        c = clamp(rgba.rgb * aoS, 0.0, 1.0);
      }
      color += trans * alpha * c;
      trans *= 1.0 - alpha;
    }
  }
  fragColor = vec4(clamp(color + trans * uBackground, 0.0, 1.0), 1.0);
}
