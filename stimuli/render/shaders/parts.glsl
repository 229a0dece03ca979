// The face's parts other than skin: eyes, lashes, teeth and tongue. The renderer appends this file after
// surface.glsl (whose Surface, noise and light it uses) in every fragment stage. All colours are linear light.
// Eyes: iris and pupil on the turning eyeball; the lids' shadow, the caruncle and the wet sheen placed from
// where the lids meet the eyeball in this frame (u_opening, stimuli/render/parts.py). Lashes: procedural
// strands on the lash cards (card coordinates: u along the lid, 0..1 upper, 2..3 lower; v root to tip).

const int LASH = 5;
const int OPENING_SAMPLES = 24;
const vec2 OPENING_RANGE = vec2(-1.2, 1.2);   // azimuths of the first and last sample (radians)

uniform vec2 u_opening[2 * OPENING_SAMPLES];  // per eye (left, right) and azimuth: upper, lower lid elevation
uniform vec3 u_eye_world[2];                  // the eye centres in this frame's world space (left, right)
uniform float u_inner_corner[2];              // azimuth of each eye's inner corner (where its lids meet)
uniform float u_eye_closed[2];                // 0 (open) .. 1 (closed): how far each eye's lids have met

struct Part {
    Surface s;
    float alpha;   // coverage (lashes; 1 elsewhere)
    float sheen;   // strength of the wet surface's mirror reflection of the surroundings
};

Surface plain_surface(vec3 albedo, float gloss, float occlusion) {
    Surface s;
    s.albedo = albedo;
    s.wrap = vec3(0.0);
    s.gloss = gloss;
    s.spec_scale = 1.0;
    s.occlusion = occlusion;
    s.tint_share = 0.0;
    s.bump = vec2(0.0);
    s.height = 0.0;             // no wrinkles on the parts
    s.detail = vec3(1.0);       // and all the diffuse light follows the one normal (shade() reads both)
    s.smooth_normal = vec3(0.0);
    return s;
}

// The lids' elevations (upper, lower) over eye k at azimuth az, between the frame's samples.
vec2 lids_at(int k, float az) {
    float x = clamp((az - OPENING_RANGE.x) / (OPENING_RANGE.y - OPENING_RANGE.x), 0.0, 1.0) * float(OPENING_SAMPLES - 1);
    int i = min(int(x), OPENING_SAMPLES - 2);
    return mix(u_opening[k * OPENING_SAMPLES + i], u_opening[k * OPENING_SAMPLES + i + 1], x - float(i));
}

// --- eyes -------------------------------------------------------------------------------------------

vec3 iris_colour(vec3 d, float ang, float iris_r, float pupil_r) {
    float phi = atan(d.y, d.x);
    float r = clamp((ang - pupil_r) / (iris_r - pupil_r), 0.0, 1.0);   // 0 at the pupil, 1 at the limbus
    // radial fibres and crypts; a lighter collarette ring around the pupil, a dark limbal ring outside
    float fibres = value_noise(vec2(phi * 26.0, r * 3.0)) * 0.6 + value_noise(vec2(phi * 61.0, r * 5.0 + 3.0)) * 0.4;
    float crypts = smoothstep(0.6, 0.85, value_noise(vec2(phi * 14.0, r * 9.0 + 11.0))) * smoothstep(0.25, 0.4, r)
                   * (1.0 - smoothstep(0.6, 0.75, r));
    vec3 major = u_iris, minor = u_iris * vec3(0.55, 0.5, 0.45);
    vec3 col = mix(minor, major, fibres);
    col = mix(col, u_iris * vec3(1.6, 1.45, 1.1) + vec3(0.02, 0.015, 0.0), (1.0 - smoothstep(0.12, 0.3, r)) * 0.55);
    col *= 1.0 - 0.3 * crypts;
    col *= mix(1.0, 0.35, smoothstep(0.8, 1.0, r));
    return col;
}

Part eye_part(vec3 rest, vec3 world) {
    int k = rest.x > 0.0 ? 0 : 1;
    float side = k == 0 ? 1.0 : -1.0;
    vec3 c = k == 0 ? u_eye_l : u_eye_r;
    // the iris and pupil turn with the eyeball: its rest-pose direction
    vec3 d = normalize(rest - c);
    float ang = acos(clamp(d.z, -1.0, 1.0));
    float iris_r = 0.50, pupil_r = 0.17;
    // the lids stay with the head: the direction in the head's frame
    vec3 q = normalize(transpose(u_model_rotation) * (world - u_eye_world[k]));
    float az = atan(side * q.x, q.z), el = asin(clamp(q.y, -1.0, 1.0));
    vec2 lids = lids_at(k, az);
    float below_upper = lids.x - el, above_lower = el - lids.y, height = max(lids.x - lids.y, 0.0);

    // sclera: white, greyer and a little pink toward the corners and the hidden parts, with faint vessels
    // (the noise of the vessels and of the iris only where it shows: a branch that skips them leaves every
    // other fragment exactly as the full expression would, and llvmpipe skips a branch no fragment of a block
    // takes)
    float corner = 1.0 - smoothstep(0.6, 1.0, abs(az));
    float veins = 0.0;
    if (ang > 0.9)
        veins = smoothstep(0.62, 0.9, value_noise(vec2(atan(q.y, side * q.x) * 14.0, ang * 9.0)))
                * smoothstep(0.9, 1.3, ang);
    vec3 sclera = u_sclera * mix(vec3(1.0), vec3(1.0, 0.86, 0.82), 0.4 * (1.0 - corner) + 0.3 * veins);
    sclera *= mix(1.0, 0.85, smoothstep(0.9, 1.5, ang));
    vec3 col = sclera;
    if (ang < iris_r + 0.025) {
        col = mix(iris_colour(d, ang, iris_r, pupil_r), sclera, smoothstep(iris_r - 0.015, iris_r + 0.025, ang));
        col = mix(vec3(0.006), col, smoothstep(pupil_r - 0.015, pupil_r + 0.01, ang));
    }

    // the caruncle and the plica at the inner corner: pink, moist tissue in the opening's medial end
    float inner = u_inner_corner[k];
    float caruncle = 1.0 - smoothstep(inner + 0.07, inner + 0.14, az);
    float plica = (1.0 - smoothstep(inner + 0.14, inner + 0.21, az)) * (1.0 - caruncle);
    col = mix(col, vec3(0.5, 0.24, 0.21), caruncle * 0.85);
    col = mix(col, col * vec3(1.0, 0.8, 0.76), plica * 0.5);

    // light from the lids: a soft shadow band under the upper lid (its margin and lashes), a thin contact shadow
    // at the lower lid, the corners darker where the lids close in, and the eyeball's sides, which turn away
    // under the canthi, in the socket's shade
    float occ = mix(0.4, 1.0, smoothstep(-0.04, 0.11, below_upper));
    occ *= mix(0.65, 1.0, smoothstep(-0.02, 0.06, above_lower));
    occ *= mix(0.5, 1.0, smoothstep(0.03, 0.25, height));
    occ *= mix(1.0, 0.6, smoothstep(0.8, 1.15, abs(az)));
    Part p;
    p.s = plain_surface(col, mix(0.95, 0.8, caruncle), occ);
    p.s.spec_scale = 3.0 * smoothstep(0.0, 0.08, below_upper);
    p.alpha = 1.0;
    p.sheen = occ * mix(1.0, 0.6, caruncle);
    return p;
}

// --- lashes -----------------------------------------------------------------------------------------

// Cover of one layer of strands at card point (u, v): n strands per unit of u, each with its own place,
// length and thickness; box-filtered over the pixel's footprint (fw: strand cells per pixel).
float lash_layer(float s, float v, float fw, float profile, float seed, float width) {
    float i = floor(s);
    float cover = 0.0;
    for (int k = -1; k <= 1; ++k) {
        float cell = i + float(k);
        float h1 = hash12(vec2(cell, seed)), h2 = hash12(vec2(seed, cell * 1.37 + 5.0));
        float centre = cell + 0.5 + (h1 - 0.5) * 0.7;
        float len = profile * mix(0.75, 1.0, h2);
        float t = clamp(v / len, 0.0, 1.0);
        float half_w = width * (0.25 + 0.75 * pow(1.0 - t, 0.8)) * mix(0.7, 1.2, h1);
        float overlap = max(0.0, min(s + 0.5 * fw, centre + half_w) - max(s - 0.5 * fw, centre - half_w));
        cover += overlap / fw * (1.0 - smoothstep(len - 0.08, len, v));
    }
    return min(cover, 1.0);
}

// Lash cover (0..1) at a card point: two layers of strands (upper lid about 140 lashes, lower about 60),
// longest over the middle and outer part of the lid, thinning to the tips; a dense line at the roots.
float lash_cover(vec2 card, float closed) {
    bool lower = card.x > 1.5;
    float u = lower ? card.x - 2.0 : card.x, v = card.y;
    float n = lower ? 26.0 : 70.0;
    // the upper card is as long as the longest lashes (shorter ones at the corners); lower lashes are shorter
    float profile = (lower ? 0.55 : 1.0) * (0.72 + 0.28 * sin(3.14159 * pow(clamp(u, 0.0, 1.0), 0.8)));
    profile *= smoothstep(-0.02, 0.05, u) * (1.0 - smoothstep(0.97, 1.02, u));
    // the strands lean toward the outer corner, the more the farther out they are
    float s = (u + 0.06 * v * v * (u - 0.3)) * n;
    float fw = max(fwidth(s), 1e-3);
    float width = lower ? 0.14 : 0.3;
    float a = lash_layer(s, v, fw, profile, lower ? 3.0 : 1.0, width);
    float b = lash_layer(s + 0.5, v, fw, profile * 0.85, lower ? 4.0 : 2.0, width * 0.8);
    float cover = 1.0 - (1.0 - a) * (1.0 - b);
    cover = max(cover, 0.8 * (1.0 - smoothstep(0.0, 0.06, v)) * step(0.0, profile - 0.05));
    // a closed upper lid comes down in front of the lower lid's margin, and the lower lashes' inner part would
    // pierce its skin: there only what hangs below it is drawn
    if (lower) cover *= mix(1.0, smoothstep(0.35, 0.6, v), closed);
    return cover;
}

Part lash_part(vec3 rest, vec2 card) {
    Part p;
    p.s = plain_surface(u_brow * 0.5, 0.55, 1.0);
    p.s.spec_scale = 0.15;
    p.alpha = lash_cover(card, u_eye_closed[rest.x > 0.0 ? 0 : 1]);
    p.sheen = 0.0;
    return p;
}

// --- the mouth's inside -------------------------------------------------------------------------------

// Tooth boundaries along each half arch (fractions of it, midline to back end): mean mesiodistal widths of the
// permanent teeth (central incisor to third molar; upper 8.5, 6.5, 7.5, 7.0, 6.5, 10.0, 9.0, 8.5 mm; lower
// 5.0, 5.5, 7.0, 7.0, 7.0, 11.0, 10.5, 10.0 mm) spread over the helper's arch.
const float UPPER_TEETH[9] = float[9](0.0, 0.134, 0.236, 0.354, 0.465, 0.567, 0.724, 0.866, 1.0);
const float LOWER_TEETH[9] = float[9](0.0, 0.079, 0.167, 0.278, 0.389, 0.5, 0.675, 0.841, 1.0);

// Light inside the mouth: the lips' opening lets it in (no shadow maps: a scalar stands in), most on what lies
// at the opening, least at the back.
float mouth_occlusion(float front) {
    return mix(0.03, 1.0, u_mouth_light) * mix(0.25, 1.0, front);
}

// Teeth on a dental arch at tooth coordinates (u along the arch, 2 +- 1 upper and -2 +- 1 lower; v 0 at the
// biting edge, + toward the labial gums, - the lingual face): separate crowns with rounded incisal corners and
// dark gaps, enamel that is greyer and more translucent at the edge and warmer at the neck, pink gums with
// papillae between the teeth. Sets keep = false where a rounded corner leaves nothing (the gap between two
// crowns at the edge, where what lies behind shows).
Part teeth_part(vec2 card, out bool keep) {
    bool upper = card.x > 0.0;
    float a = abs(card.x - (upper ? 2.0 : -2.0)), v = card.y;
    int i = 0;
    for (int k = 1; k < 8; ++k)
        if (a > (upper ? UPPER_TEETH[k] : LOWER_TEETH[k])) i = k;
    float b0 = upper ? UPPER_TEETH[i] : LOWER_TEETH[i], b1 = upper ? UPPER_TEETH[i + 1] : LOWER_TEETH[i + 1];
    float t = (a - b0) / (b1 - b0);                   // across the tooth, 0 toward the midline
    float width = b1 - b0;
    // distances in units of the face's height (edge to the labial far edge), the half arch about 3.9 of them
    float dx = min(t, 1.0 - t) * width * 3.9, dv = abs(v);
    // the crown's outline at the edge: rounded corners, rounder on canines and the back teeth
    float r = i == 0 ? 0.05 : (i == 1 ? 0.08 : 0.12);
    vec2 q = vec2(r) - vec2(dx, dv);
    keep = !(q.x > 0.0 && q.y > 0.0 && dot(q, q) > r * r);
    // the gum line: the crown is about 0.6 of the face high at its middle; papillae reach down between teeth
    float crown = (upper ? 0.62 : 0.55) - 0.12 * (1.0 - smoothstep(0.0, 0.25, dx / (width * 3.9 * 0.5)));
    float gum = smoothstep(crown - 0.03, crown + 0.03, v);
    float h = hash12(vec2(float(i), upper ? 1.0 : 2.0));
    vec3 enamel = vec3(0.56, 0.53, 0.45) * (0.94 + 0.1 * h);
    enamel = mix(enamel, vec3(0.55, 0.57, 0.6), 0.3 * (1.0 - smoothstep(0.0, 0.06, dv)));   // translucent edge
    enamel = mix(enamel, enamel * vec3(1.0, 0.93, 0.8), smoothstep(0.3, 0.6, v));         // warmer neck
    // the gaps: open near the edge and the gums, a fine contact line between
    float open_gap = max(1.0 - smoothstep(0.05, 0.2, dv), smoothstep(crown - 0.2, crown, dv));
    enamel *= mix(mix(0.6, 0.3, open_gap), 1.0, smoothstep(0.0, mix(0.012, 0.035, open_gap), dx));
    vec3 gums = mix(u_lip, vec3(0.55, 0.22, 0.21), 0.5);
    vec3 col = mix(enamel, gums, gum);
    if (v < 0.0) col *= 0.6;  // the lingual face, turned into the mouth
    Part p;
    p.s = plain_surface(col, mix(0.75, 0.55, gum), 0.85 * mouth_occlusion(1.0 - smoothstep(0.25, 0.8, a)));
    p.s.spec_scale = 1.0;
    p.alpha = 1.0;
    p.sheen = 0.4 * p.s.occlusion;
    return p;
}

// The tongue: a moist dark pink, its papillae a fine mottle, a groove down its middle, darker toward the back.
Part tongue_part(vec3 rest) {
    float mottle = value_noise(rest.xz * 260.0) * 0.6 + value_noise(rest.xz * 610.0 + 7.0) * 0.4;
    vec3 col = vec3(0.34, 0.10, 0.10) * (0.85 + 0.3 * mottle);
    col *= 1.0 - 0.35 * (1.0 - smoothstep(0.0, 0.03, abs(rest.x)));
    float front = smoothstep(u_mouth_z - 0.75, u_mouth_z - 0.25, rest.z);
    Part p;
    p.s = plain_surface(col, 0.55 + 0.2 * mottle, mouth_occlusion(front) * 0.6);
    p.s.wrap = vec3(0.3, 0.1, 0.1);
    p.alpha = 1.0;
    p.sheen = 0.4 * p.s.occlusion;
    return p;
}

// The mouth cavity's inside (drawn here where a triangle lies wholly in it; at its edge the skin's shading
// blends into it with the same albedo and light): darker the deeper it lies, to the throat's near black.
Part cavity_part(vec3 rest) {
    Part p;
    p.s = plain_surface(vec3(0.10, 0.018, 0.018), 0.35, skin_occlusion(0.0, 1.0)
                        * mix(0.12, 1.0, smoothstep(u_mouth_z - 0.8, u_mouth_z - 0.15, rest.z)));
    p.s.wrap = SKIN_WRAP;
    p.s.spec_scale = 0.2;
    p.alpha = 1.0;
    p.sheen = 0.0;
    return p;
}

// The surface of a part at a rest-pose point (world: its position in this frame; card: lash card or tooth
// coordinates). keep = false: nothing of the part is here (the gaps between the crowns' rounded corners).
// The colour pass compiles it three times, for the ranges the renderer draws apart (stimuli.render.parts.
// DrawOrder): with EYES, with LASHES, and with MOUTH (teeth, tongue, cavity): llvmpipe pays for every branch
// that any fragment of a block takes, so one program for all would make each part pay for the others' shading.
// Without any of them (the part pass) it serves every part.
Part part_at(int mat, vec3 rest, vec3 world, vec2 card, out bool keep) {
    keep = true;
#if defined(EYES)
    return eye_part(rest, world);
#elif defined(LASHES)
    return lash_part(rest, card);
#else
#ifndef MOUTH
    if (mat == EYE) return eye_part(rest, world);
    if (mat == LASH) return lash_part(rest, card);
#endif
    if (mat == TEETH) return teeth_part(card, keep);
    if (mat == TONGUE) return tongue_part(rest);
    return cavity_part(rest);  // drawn with the parts, the cavity's triangles are skin with the cavity's weight
#endif
}

// A lash card seen at a grazing angle shows its strands through a longer path: their cover adds up (a layer's
// optical depth over the cosine of the view angle, at most 6 layers).
float part_alpha(float alpha, vec3 n, vec3 v) {
    if (alpha >= 1.0) return 1.0;
    return 1.0 - pow(1.0 - alpha, min(1.0 / max(abs(dot(n, v)), 1e-3), 6.0));
}

// The wet surface's mirror image of the surroundings (the hemispheric sky and ground), Schlick-weighted.
vec3 part_sheen(float sheen, vec3 n, vec3 v) {
    if (sheen <= 0.0) return vec3(0.0);
    vec3 r = reflect(-v, n);
    float c = 1.0 - clamp(dot(n, v), 0.0, 1.0);
    float fres = 0.02 + 0.98 * c * c * c * c * c;
    return sheen * fres * mix(u_ground, u_sky, 0.5 + 0.5 * r.y);
}
