// The face's surface and light, shared by the colour pass (face.frag.glsl) and the region pass
// (regions.frag.glsl); the renderer prepends the #version line and appends parts.glsl (the eyes, lashes,
// teeth and tongue). All colours are linear light.
// Skin: wrapped diffuse with a red-shifted wrap (a cheap subsurface-scattering approximation) plus a
// Schlick-Fresnel Blinn-Phong specular; eyebrows, lips and skin grain are procedural in rest-pose
// space (no UV seams), so they stay attached to the skin as it moves.

uniform vec3 u_camera;
uniform vec3 u_light_dir[3];      // direction *towards* each light, world space
uniform vec3 u_light_rgb[3];      // linear radiance scale of each light
uniform vec3 u_sky;               // hemispheric ambient: from above
uniform vec3 u_ground;            // and from below
uniform vec3 u_skin;              // linear albedo of the skin
uniform vec3 u_lip;               // linear albedo of the lips
uniform vec3 u_brow;              // linear albedo of brow hair
uniform vec3 u_iris;              // linear albedo of the iris
uniform vec3 u_eye_l;             // rest-pose eye centres (subject's left, +x; right, -x)
uniform vec3 u_eye_r;
uniform vec4 u_brow_l;            // per brow: inner x, outer x, base y above the eye centre, arch height
uniform float u_brow_thickness;   // at the inner end (the tail tapers to a third of it)
uniform vec4 u_mouth;             // lip seam y, corner half-width, upper and lower vermilion height
uniform float u_mouth_z;          // rest-pose z of the lips' front; the lip mask fades behind it
uniform float u_mouth_light;      // 0 (lips closed) .. 1 (wide open): how much light enters the mouth
uniform vec3 u_lid;               // linear albedo of the upper eyelids' skin
uniform vec3 u_sclera;            // linear albedo of the sclera
uniform vec3 u_tint_delta[4];     // linear albedo change of each regional tint at full weight
uniform float u_grain;            // strength of the skin grain (pores, fine normal variation); 0 = smooth
uniform mat3 u_model_rotation;    // rest-pose axes to world axes (for the skin grain's slope)



const int SKIN = 0, EYE = 1, TEETH = 2, TONGUE = 3;  // the mouth cavity is skin with v_cavity = 1

float hash12(vec2 p) {
    vec3 p3 = fract(vec3(p.xyx) * 0.1031);
    p3 += dot(p3, p3.yzx + 33.33);
    return fract((p3.x + p3.y) * p3.z);
}

float value_noise(vec2 p) {
    vec2 i = floor(p), f = fract(p);
    vec2 u = f * f * (3.0 - 2.0 * f);
    return mix(mix(hash12(i), hash12(i + vec2(1, 0)), u.x), mix(hash12(i + vec2(0, 1)), hash12(i + vec2(1, 1)), u.x), u.y);
}

// Coverage of brow hair at a rest-pose point (0 = bare skin, 1 = dense hair).
float brow_coverage(vec3 r) {
    float ax = abs(r.x);
    float u = (ax - u_brow_l.x) / (u_brow_l.y - u_brow_l.x);      // 0 at the inner end, 1 at the tail
    if (u < -0.15 || u > 1.1 || r.z < u_eye_l.z - 0.1) return 0.0;
    float uc = clamp(u, 0.0, 1.0);
    float eye_y = u_eye_l.y;
    float centre = eye_y + u_brow_l.z + u_brow_l.w * sin(3.14159 * pow(uc, 0.75)) - 0.03 * uc * uc;
    float half_t = u_brow_thickness * mix(1.0, 0.33, uc) * 0.5;
    float d = abs(r.y - centre) / half_t;
    if (d > 1.0) return 0.0;  // most of the face: skip the strand noise
    float body = 1.0 - smoothstep(0.55, 1.0, d);
    body *= smoothstep(-0.15, 0.05, u) * (1.0 - smoothstep(0.92, 1.1, u));
    // hair strands: fine noise stretched along the growth direction (up at the head, sideways at the tail)
    float ang = mix(1.35, 0.25, uc);
    vec2 dir = vec2(cos(ang) * sign(r.x), sin(ang));
    vec2 q = vec2(dot(r.xy, vec2(-dir.y, dir.x)), dot(r.xy, dir));
    float strands = value_noise(q * vec2(420.0, 40.0)) * 0.6 + value_noise(q * vec2(900.0, 90.0)) * 0.4;
    return clamp(body * (0.55 + 0.75 * strands), 0.0, 1.0);
}

// Coverage of the vermilion (red of the lips) at a rest-pose point, with a Cupid's bow on the upper lip.
float lip_coverage(vec3 r) {
    float u = abs(r.x) / u_mouth.y;
    if (u > 1.15 || abs(r.y - u_mouth.x) > 0.2) return 0.0;
    float shape = pow(max(1.0 - u * u, 0.0), 0.55);
    float bow = 0.012 * (1.0 - smoothstep(0.0, 0.28, u)) - 0.006 * smoothstep(0.12, 0.3, u) * (1.0 - smoothstep(0.3, 0.6, u));
    float dy = r.y - (u_mouth.x + 0.02 * u * u);
    float top = u_mouth.z * shape - bow;
    float bottom = -u_mouth.w * pow(max(1.0 - u * u, 0.0), 0.7);
    float e = 0.006;
    float inside = smoothstep(bottom - e, bottom + e, dy) * (1.0 - smoothstep(top - e, top + e, dy));
    return inside * smoothstep(u_mouth_z - 0.45, u_mouth_z - 0.3, r.z);
}

// Value noise with its analytic gradient (for the skin grain's normal variation).
vec3 value_noise_grad(vec2 p) {
    vec2 i = floor(p), f = fract(p);
    vec2 u = f * f * (3.0 - 2.0 * f), du = 6.0 * f * (1.0 - f);
    float a = hash12(i), b = hash12(i + vec2(1, 0)), c = hash12(i + vec2(0, 1)), d = hash12(i + vec2(1, 1));
    float value = a + (b - a) * u.x + (c - a) * u.y + (a - b - c + d) * u.x * u.y;
    vec2 grad = du * vec2(b - a + (a - b - c + d) * u.y, c - a + (a - b - c + d) * u.x);
    return vec3(value, grad);
}

struct Surface {
    vec3 albedo;
    vec3 wrap;         // per-channel diffuse wrap (the subsurface approximation)
    float gloss;
    float spec_scale;
    float occlusion;   // light reaching the surface (the mouth's inside is shaded by the lips)
    float tint_share;  // how much of the skin's albedo (and so of a tint) shows here: brows and cavity hide it
    vec2 bump;         // skin-grain slope in rest-pose x, y
    float height;      // expression wrinkles' height (rig units; the colour pass bumps the normal with it)
    vec3 detail;       // per channel, the share of the diffuse light that follows the detailed normal (the
                       // rest follows the smooth one: subsurface scattering blurs small relief, red most)
    vec3 smooth_normal;
};

// How much of the skin's albedo (and so of a tint) shows through brow hair (coverage 0..1) and the mouth cavity.
float tint_share(float brow, float cavity) {
    return (1.0 - 0.92 * brow) * (1.0 - cavity);
}

const vec3 SKIN_WRAP = vec3(0.35, 0.16, 0.12);  // the skin's per-channel diffuse wrap (subsurface approximation)

// Light reaching the skin: all of it outside, a share inside the lips and the mouth cavity.
float skin_occlusion(float inner, float cavity) {
    return mix(1.0, mix(0.08, 0.6, u_mouth_light), max(inner, cavity));
}

// The surface at a rest-pose point. tint: the four regional tints' weights at this point; lid: the upper
// eyelid region's weight.
Surface surface_at(int mat, vec3 rest, float cavity, float inner, vec4 tint, float lid) {
    Surface s;
    s.wrap = vec3(0.0);
    s.gloss = 0.35;
    s.spec_scale = 1.0;
    s.tint_share = 0.0;
    s.bump = vec2(0.0);
    s.height = 0.0;
    s.detail = vec3(1.0);
    s.smooth_normal = vec3(0.0);
    if (mat == SKIN) {
        float brow = brow_coverage(rest);
        float lips = lip_coverage(rest);
        vec3 albedo = mix(mix(u_skin, u_lid, lid), u_lip, lips);
        // tints change the skin's albedo linearly: the region pass relies on it to measure them
        albedo += tint.x * u_tint_delta[0] + tint.y * u_tint_delta[1] + tint.z * u_tint_delta[2] + tint.w * u_tint_delta[3];
        s.albedo = mix(albedo, u_brow, brow * 0.92);
        s.wrap = SKIN_WRAP;
        s.gloss = mix(0.35, 0.55, lips);
        s.spec_scale = mix(1.0, 0.3, brow);
        s.albedo = mix(s.albedo, vec3(0.10, 0.018, 0.018), cavity);
        s.spec_scale *= 1.0 - 0.8 * cavity;
        s.tint_share = tint_share(brow, cavity);
        s.occlusion = skin_occlusion(inner, cavity);
    } else {
        // the other parts are parts.glsl's (part_at)
        s.albedo = vec3(0.0);
        s.occlusion = 1.0;
    }
    return s;
}

// The light a unit albedo would reflect diffusely (ambient and the three lights): colour = albedo * this
// + specular. The region pass uses it to measure what a tint changed.
vec3 diffuse_light(vec3 n, vec3 wrap, float occlusion) {
    vec3 total = mix(u_ground, u_sky, 0.5 + 0.5 * n.y);
    vec3 wrap_div = 1.0 / (1.0 + wrap);
    for (int i = 0; i < 3; ++i)
        total += u_light_rgb[i] * clamp((vec3(dot(n, u_light_dir[i])) + wrap) * wrap_div, 0.0, 1.0);
    return total * occlusion;
}

// The shading normal: the geometric normal tilted by the skin grain's slope (rest-pose x and y lie close to
// the face's tangent plane; model_rotation turns them into world axes).
vec3 surface_normal(Surface s, vec3 n, mat3 model_rotation) {
    return (s.bump == vec2(0.0)) ? n : normalize(n - model_rotation * vec3(s.bump, 0.0));
}

vec3 shade(Surface s, vec3 n, vec3 v) {
    vec3 colour = s.albedo * mix(u_ground, u_sky, 0.5 + 0.5 * n.y) * s.occlusion;
    float shininess = exp2(2.0 + 9.0 * s.gloss);
    float norm = (shininess + 8.0) / 25.13;   // energy-normalised Blinn-Phong
    vec3 wrap_div = 1.0 / (1.0 + s.wrap);
    for (int i = 0; i < 3; ++i) {
        vec3 l = u_light_dir[i];
        float ndl = dot(n, l);
        vec3 lit = clamp((vec3(ndl) + s.wrap) * wrap_div, 0.0, 1.0);
        vec3 lit_smooth = clamp((vec3(dot(s.smooth_normal, l)) + s.wrap) * wrap_div, 0.0, 1.0);
        lit = s.albedo * mix(lit_smooth, lit, s.detail);
        if (ndl > 0.0) {
            vec3 h = normalize(l + v);
            float c = 1.0 - clamp(dot(h, v), 0.0, 1.0);
            float c2 = c * c;
            float fres = 0.028 + 0.972 * c2 * c2 * c;   // Schlick
            lit += s.spec_scale * fres * norm * pow(max(dot(n, h), 0.0), shininess) * ndl;
        }
        colour += s.occlusion * u_light_rgb[i] * lit;
    }
    return colour;
}
