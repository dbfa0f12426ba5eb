#version 450 core
#extension GL_ARB_shader_ballot : enable
#extension GL_ARB_gpu_shader_int64 : enable
// voxray ray marcher: DESIGN.md §5, the same contract as src/cpu/cpu_renderer.cpp.
//
// What this shader relies on (keep in step with the CPU marcher):
//  - RenderParamsBlock mirrors core/render_params.h field by field (std140: only
//    vec4 / ivec4 / mat4 members).
//  - Ray: pixel (x, y) with row 0 at the top; perspective or orthographic as in §5.
//    The ray is moved to index space; t stays in world units.
//  - Interval [t0, t1]: the box [-0.5, n-0.5]^3 intersected with every clip
//    half-space dot(plane, (i,j,k,1)) < 0, with t >= 0. Clipped space is skipped.
//  - Samples at t0 + (k + j)·Δ below t1; j = 0.5 without jitter, else the blue-noise
//    value of (x mod 64, y mod 64) shifted by frame·0.618... (fract).
//  - Values: trilinear / nearest in index space, clamped to the border, mapped to data
//    units by u_valueScale / u_valueOffset (the texture unit's filter along the ray,
//    a written-out exact filter for the isosurface search; see valueExact).
//  - Empty-space skipping (core/empty_space.h): a sample in an unoccupied brick jumps to
//    the first lattice sample past the brick; skipped samples are not counted.
//  - TF: 4096-entry tables over [lo, hi], entry i at lo + i (hi-lo)/4095;
//    u_tfStep holds the alpha corrected for Δ (composite), u_tf the raw one.
layout(std140, binding = 0) uniform RenderParamsBlock {
  mat4 indexFromWorld;
  mat4 worldFromIndex;
  mat4 gradientToWorld;
  vec4 cameraPosition;
  vec4 cameraForward;
  vec4 cameraRight;
  vec4 cameraUp;
  vec4 dims;
  vec4 background;
  vec4 march;
  vec4 tfRange;
  vec4 shadingTerms;
  vec4 shadingControl;
  vec4 lightColor;
  vec4 lightPosition;
  ivec4 mode;
  ivec4 image;
  vec4 dataRange;
  vec4 clipPlanes[64];
} P;

layout(std430, binding = 1) buffer SampleCounts { uint sampleCounts[]; };

layout(binding = 0) uniform sampler3D u_volume;
layout(binding = 1) uniform sampler2D u_tf;
layout(binding = 2) uniform sampler2D u_tfStep;
layout(binding = 3) uniform sampler2D u_noise;
layout(binding = 4) uniform usampler3D u_occupancy;  // 1 per 8^3 brick that may contribute
layout(binding = 5) uniform sampler3D u_brickRange;  // min, max of each brick (with apron)
uniform float u_valueScale;
uniform float u_valueOffset;
uniform int u_frame;

layout(location = 0) out vec4 o_color;

const int kModeComposite = 0, kModeAccumulate = 1, kModeMip = 2, kModeMinip = 3, kModeAverage = 4,
          kModeIsosurface = 5;
// The program is compiled once for each mode and kind of volume texture
// (GlRenderer::programFor puts these two defines after #version): with both constant,
// the compiler keeps only the mode's own loop and drops the non-finite checks of integer
// volumes. Branches on a uniform stay in llvmpipe's code, and each costs in every sample.
const int kMode = VOXRAY_MODE;                          // P.mode.x
const bool kFloatVolume = VOXRAY_FLOAT_VOLUME != 0;     // only a float texture holds NaN or Inf
const int kBisectionSteps = 10;
const int kTfSize = 4096;

vec3 g_origin, g_dir, g_worldOrigin, g_worldDir;
vec3 g_invDims, g_texOrigin, g_texDir;  // texture = (index + 0.5) / n
vec3 g_invDir;
float g_t0, g_t1;
uint g_samples = 0u;

float voxel(ivec3 i) { return texelFetch(u_volume, i, 0).r; }

// Along the ray: the texture unit's trilinear (or nearest) filter at (index + 0.5) / n,
// clamped to the edge — three times faster than fetching 8 texels on llvmpipe.
float value(vec3 p) { return texture(u_volume, (p + 0.5) * g_invDims).r * u_valueScale + u_valueOffset; }
// The ray's sample k in texture coordinates, without the index-space detour.
float sampleAt(float t) { return texture(u_volume, g_texOrigin + t * g_texDir).r * u_valueScale + u_valueOffset; }

// For the isosurface search: the same reconstruction written out from texel fetches with
// the CPU marcher's arithmetic. Hardware filters keep as few as 8 bits of the weights
// (llvmpipe, most GPUs), which moves an isosurface by up to 1/256 voxel — visible as
// speckle on thin bone (32.7 dB against the CPU, 92 dB with this).
float valueExact(vec3 p) {
  vec3 pmax = P.dims.xyz - 1.0;
  p = clamp(p, vec3(0.0), pmax);
  if (P.mode.y == 1) return voxel(ivec3(p + 0.5)) * u_valueScale + u_valueOffset;
  ivec3 i = min(ivec3(p), ivec3(pmax));
  vec3 f = p - vec3(i);
  ivec3 d = ivec3(lessThan(vec3(i + 1), P.dims.xyz));
  float c00 = mix(voxel(i), voxel(i + ivec3(d.x, 0, 0)), f.x);
  float c10 = mix(voxel(i + ivec3(0, d.y, 0)), voxel(i + ivec3(d.x, d.y, 0)), f.x);
  float c01 = mix(voxel(i + ivec3(0, 0, d.z)), voxel(i + ivec3(d.x, 0, d.z)), f.x);
  float c11 = mix(voxel(i + ivec3(0, d.y, d.z)), voxel(i + d), f.x);
  return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z) * u_valueScale + u_valueOffset;
}

// A value that is not finite (from NaN or Inf voxels of a float volume) is transparent,
// as in TransferTable::lookup, and is left out of MIP, MinIP, average and accumulate.
bool finite(float v) { return !kFloatVolume || (!isnan(v) && !isinf(v)); }

vec4 lookup(sampler2D table, float v) {
  if (!finite(v)) return vec4(0.0);
  float u = clamp((v - P.tfRange.x) * P.tfRange.z, 0.0, 1.0);
  return texture(table, vec2((u * float(kTfSize - 1) + 0.5) / float(kTfSize), 0.5));
}

void clipToPlane(vec4 plane, inout float t0, inout float t1) {
  float f0 = dot(plane.xyz, g_origin) + plane.w;
  float slope = dot(plane.xyz, g_dir);
  if (slope == 0.0) {
    if (!(f0 < 0.0)) t1 = -1.0;
    return;
  }
  float t = -f0 / slope;
  if (slope > 0.0) t1 = min(t1, t);
  else t0 = max(t0, t);
}

void setupRay(int x, int y) {
  float u = (float(x) + 0.5) / float(P.image.x) * 2.0 - 1.0;
  float v = 1.0 - (float(y) + 0.5) / float(P.image.y) * 2.0;
  vec3 forward = P.cameraForward.xyz, right = P.cameraRight.xyz, up = P.cameraUp.xyz;
  vec3 origin = P.cameraPosition.xyz, direction;
  if (P.cameraPosition.w == 0.0) {
    float tanHalf = P.cameraForward.w, aspect = P.cameraRight.w;
    direction = normalize(forward + u * tanHalf * aspect * right + v * tanHalf * up);
  } else {
    float h = P.cameraUp.w, aspect = P.cameraRight.w;
    origin += u * (h * aspect * 0.5) * right + v * (h * 0.5) * up;
    direction = forward;
  }
  g_worldOrigin = origin;
  g_worldDir = direction;
  g_origin = (P.indexFromWorld * vec4(origin, 1.0)).xyz;
  g_dir = mat3(P.indexFromWorld) * direction;
  float t0 = 0.0, t1 = 1.0 / 0.0;
  for (int a = 0; a < 3; ++a) {
    float lo = -0.5, hi = P.dims[a] - 0.5;
    float o = g_origin[a], d = g_dir[a];
    if (abs(d) < 1e-12) {
      if (o < lo || o > hi) t1 = -1.0;
      continue;
    }
    float ta = (lo - o) / d, tb = (hi - o) / d;
    t0 = max(t0, min(ta, tb));
    t1 = min(t1, max(ta, tb));
  }
  for (int k = 0; k < P.mode.z; ++k) clipToPlane(P.clipPlanes[k], t0, t1);
  g_t0 = t0;
  g_t1 = t1;
  g_invDims = 1.0 / P.dims.xyz;
  g_texOrigin = (g_origin + 0.5) * g_invDims;
  g_texDir = g_dir * g_invDims;
  g_invDir = 1.0 / g_dir;
}

const int kBrickShift = 3;

// Empty-space skipping, decided once per brick a ray enters (core/empty_space.h), with
// the CPU marcher's arithmetic: the brick holding pos, and the t where the ray leaves it.
ivec3 brickOf(vec3 pos) { return ivec3(clamp(pos, vec3(0.0), P.dims.xyz - 1.0)) >> kBrickShift; }

// The t where the ray leaves brick b across axis a (infinity where it runs parallel to it).
float crossingT(ivec3 b, int a) {
  float d = g_dir[a];
  if (d == 0.0) return 1.0 / 0.0;
  return (float((d > 0.0 ? b[a] + 1 : b[a]) << kBrickShift) - g_origin[a]) * g_invDir[a];
}

float brickExit(ivec3 b) { return min(crossingT(b, 0), min(crossingT(b, 1), crossingT(b, 2))); }

// The t of lattice sample k, and the index of the first sample at or past t (as a float: it
// may be negative or huge), as the CPU marcher's sampleT and latticeIndexAtOrPast.
float sampleT(int k, float j) { return g_t0 + (float(k) + j) * P.dims.w; }
float latticeIndexAtOrPast(float t, float j) { return ceil((t - g_t0) / P.dims.w - j); }

// The index of the first sample at or past tExit, and at least k + 1.
int firstSampleAfter(float tExit, int k, float j) {
  float next = latticeIndexAtOrPast(tExit, j);
  return next > float(k) ? int(min(next, 1e8)) : k + 1;
}

// Composite, accumulate, isosurface: -1 when sample k's brick is occupied (brickEnd
// becomes the t where the ray leaves it), else the sample to continue from.
int skipFrom(vec3 pos, int k, float j, inout float brickEnd) {
  ivec3 b = brickOf(pos);
  float tExit = brickExit(b);
  if (texelFetch(u_occupancy, b, 0).r != 0u) {
    brickEnd = tExit;
    return -1;
  }
  return firstSampleAfter(tExit, k, j);
}

int sampleCount(float j) {
  float n = latticeIndexAtOrPast(g_t1, j);
  return n > 0.0 ? int(min(n, 1e8)) : 0;
}

// `exact`: take the gradient with the written-out filter (the isosurface, where it is one
// gradient per pixel and the hardware filter's coarse weights would show in the normals).
vec3 shade(vec3 color, vec3 p, float t, bool exact) {
  float h = P.shadingControl.y;
  vec3 g = exact ? vec3(valueExact(p + vec3(h, 0, 0)) - valueExact(p - vec3(h, 0, 0)),
                        valueExact(p + vec3(0, h, 0)) - valueExact(p - vec3(0, h, 0)),
                        valueExact(p + vec3(0, 0, h)) - valueExact(p - vec3(0, 0, h)))
                 : vec3(value(p + vec3(h, 0, 0)) - value(p - vec3(h, 0, 0)),
                        value(p + vec3(0, h, 0)) - value(p - vec3(0, h, 0)),
                        value(p + vec3(0, 0, h)) - value(p - vec3(0, 0, h)));
  g = mat3(P.gradientToWorld) * (g / (2.0 * h));
  float len = length(g);
  vec3 n = len > 0.0 ? -g / len : vec3(0.0);
  vec3 l = P.shadingControl.z != 0.0 ? -g_worldDir : normalize(P.lightPosition.xyz - (g_worldOrigin + t * g_worldDir));
  vec3 hv = normalize(l - g_worldDir);
  vec3 light = P.lightColor.rgb;
  float diffuse = max(dot(n, l), 0.0);
  float specular = P.shadingTerms.z > 0.0 ? pow(max(dot(n, hv), 0.0), P.shadingTerms.w) : 0.0;
  return color * (P.shadingTerms.x + P.shadingTerms.y * diffuse) * light + P.shadingTerms.z * specular * light;
}

// Whether b holds in any of the invocations that run together with this one (on llvmpipe the
// lanes of one vector), or where the driver has no ballot, in this one. Written as a count of
// lanes against the lanes running: `ballotARB(b) != 0`, `findLSB` of the ballot and
// `anyInvocationARB(b)` give the same answers, but with them llvmpipe 22.3 ran composite()
// 2.4-2.9x slower (the same passes; docs/RENDERING.md).
#if defined(GL_ARB_shader_ballot) && defined(GL_ARB_gpu_shader_int64)
int lanesWith(bool b) {
  uvec2 lanes = unpackUint2x32(ballotARB(b));
  return bitCount(lanes.x) + bitCount(lanes.y);
}
bool anyLane(bool b) { return lanesWith(b) >= min(1, lanesWith(true)); }
#else
bool anyLane(bool b) { return b; }
#endif

// Front to back. A shaded sample's gradient is six more filtered fetches; under lane masks
// (llvmpipe) shading inside the sample loop costs them in every pass, for samples that are
// transparent or skipped too. So the inner loop only samples, and stops in the pass where a
// sample shows in any lane; the others stop with it wherever they are, and every lane then
// goes on from there. A pass costs the six fetches only where some lane's sample shows.
vec4 composite(float j) {
  int n = sampleCount(j);
  vec3 color = vec3(0.0);
  float alpha = 0.0;
  bool shading = P.shadingControl.w != 0.0, skipping = P.mode.w != 0;
  float brickEnd = -1.0;
  for (int k = 0; k < n;) {
    float t = 0.0, v = 0.0;
    vec4 c = vec4(0.0);  // stays transparent through a skip
    while (k < n) {
      t = sampleT(k, j);
      int next = -1;
      if (skipping && t >= brickEnd) next = skipFrom(g_origin + t * g_dir, k, j, brickEnd);
      if (next >= 0) {
        k = next;
      } else {
        ++g_samples;
        v = sampleAt(t);
        c = lookup(u_tfStep, v);
        if (c.a <= 0.0) ++k;
      }
      if (anyLane(c.a > 0.0)) break;
    }
    if (c.a > 0.0) {  // sample k shows
      vec3 rgb = c.rgb;
      if (shading && v >= P.shadingControl.x) rgb = shade(rgb, g_origin + t * g_dir, t, false);
      float w = (1.0 - alpha) * c.a;
      color += w * rgb;
      alpha += w;
      ++k;
      if (alpha >= P.march.x) break;
    }
  }
  return vec4(color, alpha);
}

vec4 accumulate(float j) {
  int n = sampleCount(j);
  float acc = 0.0;
  bool skipping = P.mode.w != 0;
  float brickEnd = -1.0;
  for (int k = 0; k < n; ++k) {
    float t = sampleT(k, j);
    if (skipping && t >= brickEnd) {
      int next = skipFrom(g_origin + t * g_dir, k, j, brickEnd);
      if (next >= 0) {
        k = next - 1;
        continue;
      }
    }
    ++g_samples;
    float v = sampleAt(t);
    float s = finite(v) ? clamp((v - P.tfRange.x) * P.tfRange.z, 0.0, 1.0) : 0.0;
    acc += P.march.z * (1.0 - acc) * s;
    if (acc >= P.march.x) break;
  }
  return vec4(acc);
}

// One sample of MIP, MinIP or average folded in; false once the result cannot change (no sample
// exceeds the volume's maximum, or falls below its minimum).
bool fold(float t, inout float lo, inout float hi, inout float sum, inout int skipped) {
  ++g_samples;
  float v = sampleAt(t);
  if (!finite(v)) {
    ++skipped;
    return true;
  }
  lo = min(lo, v);
  hi = max(hi, v);
  sum += v;
  return !(kMode == kModeMip ? hi >= P.dataRange.y : kMode == kModeMinip && lo <= P.dataRange.x);
}

// Folds samples [k0, k1) in; false once the result cannot change.
bool foldSamples(int k0, int k1, float j, inout float lo, inout float hi, inout float sum, inout int skipped) {
  bool goOn = true;
  for (int k = k0; goOn && k < k1; ++k) goOn = fold(sampleT(k, j), lo, hi, sum, skipped);
  return goOn;
}

// The index of the first sample at or past t, clamped to [0, n] (t may be infinite).
int sampleAtOrPast(float t, float j, int n) { return int(clamp(latticeIndexAtOrPast(t, j), 0.0, float(n))); }

// MIP and MinIP: the bricks a ray crosses, front to back from its first sample's brick, by a 3D
// DDA (one step a brick; finding each brick from a sample's position took the exit's three axes
// and a division for the next sample). The current brick spans [tEnter, tExit): from
// -infinity for the first brick, to +infinity for the last.
struct BrickWalk {
  ivec3 brick, stepDir, bricks;
  vec3 tNext, tDelta;  // per axis: the next boundary crossed, and the t between boundaries
  int axis;            // the axis of the next crossing
  float tEnter, tExit;
  bool last;
};

// The current brick's exit: its first crossing that leads to another brick before t1. Where the
// grid ends on an axis the ray stays in the edge bricks' shell along it (their half voxel beyond
// the last centre), still crossing the other axes, as the CPU's DDA does.
void walkFindExit(inout BrickWalk w) {
  for (;;) {
    w.axis = w.tNext.x <= w.tNext.y && w.tNext.x <= w.tNext.z ? 0 : (w.tNext.y <= w.tNext.z ? 1 : 2);
    w.tExit = w.tNext[w.axis];
    w.last = !(w.tExit < g_t1);
    if (w.last) {
      w.tExit = 1.0 / 0.0;
      return;
    }
    int next = w.brick[w.axis] + w.stepDir[w.axis];
    if (next >= 0 && next < w.bricks[w.axis]) return;
    w.tNext[w.axis] = 1.0 / 0.0;
  }
}

BrickWalk walkStart(float j) {
  BrickWalk w;
  w.brick = brickOf(g_origin + sampleT(0, j) * g_dir);
  w.bricks = textureSize(u_brickRange, 0);
  for (int a = 0; a < 3; ++a) {
    w.stepDir[a] = g_dir[a] > 0.0 ? 1 : -1;
    w.tNext[a] = crossingT(w.brick, a);
    w.tDelta[a] = g_dir[a] == 0.0 ? 1.0 / 0.0 : float(1 << kBrickShift) * abs(g_invDir[a]);
  }
  w.tEnter = -1.0 / 0.0;
  walkFindExit(w);
  return w;
}

void walkOn(inout BrickWalk w) {  // to the next brick; not after the last
  w.brick[w.axis] += w.stepDir[w.axis];
  w.tNext[w.axis] += w.tDelta[w.axis];
  w.tEnter = w.tExit;
  walkFindExit(w);
}

// A brick's key for MIP (its maximum) or MinIP (minus its minimum): larger may change the result more.
float extremeKey(ivec3 brick, bool mip) {
  vec2 range = texelFetch(u_brickRange, brick, 0).rg;
  return mip ? range.y : -range.x;
}
// Whether a brick's samples can still raise the running maximum (MIP) or lower the minimum.
bool canChange(ivec3 brick, bool mip, float lo, float hi) { return extremeKey(brick, mip) > (mip ? hi : -lo); }

// [tBegin, tEnd): the ray's brick with the largest key (the first of equal ones).
void brightestBrick(float j, bool mip, out float tBegin, out float tEnd) {
  float best = -1.0 / 0.0;
  tBegin = 0.0;
  tEnd = 0.0;
  for (BrickWalk w = walkStart(j);; walkOn(w)) {
    float key = extremeKey(w.brick, mip);
    if (key > best) {
      best = key;
      tBegin = w.tEnter;
      tEnd = w.tExit;
    }
    if (w.last) break;
  }
}

vec4 reduce(float j) {
  int n = sampleCount(j);
  if (n == 0) return vec4(0.0);
  float lo = 1.0 / 0.0, hi = -1.0 / 0.0, sum = 0.0;
  int skipped = 0;
  // MIP skips a brick whose maximum cannot raise the running maximum, MinIP one whose
  // minimum cannot lower the running minimum: the result is exactly the same.
  bool mip = kMode == kModeMip, minip = kMode == kModeMinip;
  bool leap = P.mode.w != 0 && (mip || minip);
  // With skipping, the samples of the ray's brick with the highest maximum (MinIP: the lowest
  // minimum) come first, found by a walk over the ray's bricks that takes no sample: front to
  // back the maximum grows slowly and most bricks before the brightest are sampled. The order
  // does not change a maximum. (The CPU marcher does the same for the first ray of a tile row.)
  if (leap) {
    float tBegin, tEnd;
    brightestBrick(j, mip, tBegin, tEnd);
    int firstBegin = sampleAtOrPast(tBegin, j, n), firstEnd = sampleAtOrPast(tEnd, j, n);  // taken first
    bool goOn = foldSamples(firstBegin, firstEnd, j, lo, hi, sum, skipped);
    // Then front to back, brick by brick: the samples of each brick that can still change the
    // result, less those taken first. A sample that rounding gives to a neighbour lies within
    // the brick's one-voxel apron, which its range covers. On llvmpipe a loop costs its body
    // in every pass of the loop around it, even where no lane runs it (docs/RENDERING.md), so:
    // the bricks that cannot change it are walked over by a loop of their own that takes no
    // sample, and a passing brick's samples are one loop. The bricks' sample ranges follow each
    // other without overlap, so only the brick taken first begins inside [firstBegin, firstEnd),
    // and its range then ends there.
    for (BrickWalk w = walkStart(j); goOn;) {
      bool passes = canChange(w.brick, mip, lo, hi);
      while (!passes && !w.last) {
        walkOn(w);
        passes = canChange(w.brick, mip, lo, hi);
      }
      int begin = sampleAtOrPast(w.tEnter, j, n), end = passes ? sampleAtOrPast(w.tExit, j, n) : begin;
      if (begin >= firstBegin && begin < firstEnd) begin = firstEnd;
      goOn = foldSamples(begin, end, j, lo, hi, sum, skipped);
      if (w.last) break;
      walkOn(w);
    }
  } else {
    foldSamples(0, n, j, lo, hi, sum, skipped);
  }
  if (skipped == n) return vec4(0.0);  // no finite sample: transparent (the CPU's mean is NaN)
  float v = kMode == kModeMip ? hi : kMode == kModeMinip ? lo : sum / float(n - skipped);
  vec4 c = lookup(u_tf, v);
  return vec4(c.rgb * c.a, c.a);
}

float bisect(float tBelow, float tAbove, float iso) {
  for (int i = 0; i < kBisectionSteps; ++i) {
    float mid = 0.5 * (tBelow + tAbove);
    if (valueExact(g_origin + mid * g_dir) >= iso) tAbove = mid;
    else tBelow = mid;
  }
  return 0.5 * (tBelow + tAbove);
}

vec4 isosurface(float j) {
  float iso = P.march.w;
  float tPrev = g_t0;
  int n = sampleCount(j);
  float tHit = -1.0;
  if (valueExact(g_origin + tPrev * g_dir) >= iso) {
    tHit = g_t0;
  } else {
    bool skipping = P.mode.w != 0;
    float brickEnd = -1.0;
    for (int k = 0; k < n; ++k) {
      float t = sampleT(k, j);
      vec3 pos = g_origin + t * g_dir;
      if (skipping && t >= brickEnd) {
        int next = skipFrom(pos, k, j, brickEnd);
        if (next >= 0) {
          k = next - 1;
          continue;
        }
      }
      ++g_samples;
      if (valueExact(pos) >= iso) {
        // The previous lattice sample (taken or skipped: both lie below iso) brackets the hit.
        if (k > 0) tPrev = sampleT(k - 1, j);
        tHit = t;
        break;
      }
    }
    // [tPrev, tHit] refined after the loop: inside it the bisection's loop cost the search a
    // pass in every sample on llvmpipe, where no lane needed it (see reduce()).
    if (tHit >= 0.0) tHit = bisect(tPrev, tHit, iso);
  }
  if (tHit < 0.0) return vec4(0.0);
  vec3 rgb = lookup(u_tf, iso).rgb;
  if (P.shadingControl.w != 0.0) rgb = shade(rgb, g_origin + tHit * g_dir, tHit, true);
  return vec4(rgb, 1.0);
}

void main() {
  int x = int(gl_FragCoord.x);
  int y = P.image.y - 1 - int(gl_FragCoord.y);  // GL rows run bottom-up
  setupRay(x, y);
  vec4 acc = vec4(0.0);
  if (g_t0 < g_t1) {
    float j = 0.5;
    if (P.march.y != 0.0) {
      j = texelFetch(u_noise, ivec2(x & 63, y & 63), 0).r + float(u_frame) * 0.61803398875;
      j = j - floor(j);
    }
    switch (kMode) {
      case kModeComposite: acc = composite(j); break;
      case kModeAccumulate: acc = accumulate(j); break;
      case kModeMip:
      case kModeMinip:
      case kModeAverage: acc = reduce(j); break;
      case kModeIsosurface: acc = isosurface(j); break;
      default: break;
    }
  }
  float rest = 1.0 - acc.a;
  o_color = vec4(acc.rgb + rest * P.background.rgb, acc.a + rest * P.background.a);
  sampleCounts[y * P.image.x + x] += g_samples;
}
