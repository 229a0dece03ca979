// Skin detail of the colour pass: expression wrinkles, pores and fine relief, per-region gloss. The renderer
// prepends it to face.frag.glsl after surface.glsl (it uses surface.glsl's Surface and noise).
//
// Wrinkles: animated wrinkle maps after Oat (2007) and Jimenez et al. (2011): one RGBA height map in the
// face's crop of the UV atlas (stimuli/rig/data/wrinkle_maps.npz), each channel holding folds that lie apart;
// the vertex stage gives every vertex, per channel, the weight of the fold it carries (v_wrinkle), so one
// fetch serves every fold and a fold with weight 0 leaves the surface exactly as it was. The height perturbs
// the normal through its screen-space derivatives (Mikkelsen 2010, "Bump mapping unparametrized surfaces on
// the GPU": the surface gradient from dFdx/dFdy of the position and the height, no tangent frame), on the
// deformed surface, so folds follow the skin; furrows also darken (cavity), less in red, where light
// scattered in the skin comes back out.
//
// Pores and fine relief: value noise in rest space, relief at 2.2 mm and pores with fine relief at 0.9 mm
// (pits where the noise is low), each octave faded out as it nears the pixel footprint (fwidth of the rest
// position), so detail finer than a pixel fades to its mean instead of aliasing. The source head's
// enhanced-skin recipe (MPFB2 enhanced_skin) puts its pores at a scale of 2,500 per UV unit, about 0.4 mm on
// this head: finer than a pixel below 2,048 px (0.53 mm per pixel at 512, 0.26 at 1,024), so what can read is
// their texture at the finest scale a picture resolves; its pore strength (0.2 of its bump, 0.15 on the
// lips) sets their relative depth: deeper on the nose and cheeks, faint on the lips.
//
// Subsurface: besides the wrapped diffuse, the diffuse light of the detail (wrinkles, pores) is blended with
// that of the smooth normal per channel, red most, after the hybrid normals of Ma et al. (2007, "Rapid
// acquisition of specular and diffuse normal maps from polarized spherical gradient illumination"): light
// scattered under the surface blurs small relief more at longer wavelengths; the blend follows the source
// recipe's subsurface radii (1, 0.2, 0.1 for R, G, B).

uniform sampler2D u_wrinkle_map;    // signed heights, 128/255 = flat
uniform vec4 u_wrinkle_crop;        // uv -> texture coordinate: (uv - xy) * zw

in vec2 v_uv;
in vec4 v_wrinkle;                  // per channel: the weight of this vertex's fold times the channel's scale
in vec2 v_skin;                     // x: T-zone (forehead, nose, chin) weight, y: pore strength

const vec3 SKIN_DETAIL_DIFFUSE = vec3(0.4, 0.85, 0.95);  // share of the detail's diffuse shading kept per channel
// (the region pass measures what tints add without the cavity: furrows are a small share of any region, and
// the regions' untinted CIELAB under tints and folds stayed within 0.14 of an untinted render at 512 px)
const float CAVITY_DEPTH = 0.008;                        // rig units (0.8 mm): a furrow this deep is fully dark
const vec3 CAVITY_DARKEN = vec3(0.32, 0.38, 0.40);       // albedo lost at the bottom of a full cavity

// The wrinkles' height at this fragment (rig units, outward positive; exactly 0 where no fold has weight).
float wrinkle_height() {
    vec4 t = texture(u_wrinkle_map, (v_uv - u_wrinkle_crop.xy) * u_wrinkle_crop.zw);
    return dot(t * (255.0 / 127.0) - (128.0 / 127.0), v_wrinkle);
}

// Add the skin's detail to a skin surface: the wrinkles (their height, from wrinkle_height, and cavity),
// pores and relief (a slope in rest x, y, which surface_normal applies), the T-zone's gloss. footprint: one
// pixel's size in rest units (length of fwidth of the rest position), taken outside any branch.
void skin_detail(inout Surface s, vec3 rest, float cavity, float height, float footprint) {
    float open = 1.0 - cavity;                      // none of it inside the mouth
    s.height = height * open;
    float cav = clamp(-s.height / CAVITY_DEPTH, 0.0, 1.0);
    s.albedo *= 1.0 - CAVITY_DARKEN * cav;
    s.spec_scale *= 1.0 - 0.6 * cav;
    s.detail = SKIN_DETAIL_DIFFUSE;
    float tz = v_skin.x;
    s.gloss += 0.1 * tz;                            // the T-zone's oilier, shinier skin
    s.spec_scale *= 1.0 + 0.2 * tz;
    if (u_grain > 0.0) {
        // octaves finer than about two pixels fade to their mean
        float fp = max(footprint, 1e-6);
        float pores = u_grain * v_skin.y * open;
        float mottle = value_noise(rest.xy * 12.0 + 5.0) - 0.5;  // blotches of about 8 mm
        vec3 r1 = value_noise_grad(rest.xy * 45.0);                // relief, about 2.2 mm
        vec3 r2 = value_noise_grad(rest.xy * 110.0 + 17.0);        // pores and fine relief, about 0.9 mm
        // cells of two pixels or more keep their full strength; at 1.2 pixels they are gone
        float f1 = 1.0 - smoothstep(0.45, 0.8, fp * 45.0);
        float f2 = 1.0 - smoothstep(0.45, 0.8, fp * 110.0);
        // pores are pits where the fine noise is low: depth 1 - smoothstep(0, 0.35, noise)
        float t = clamp(r2.x / 0.35, 0.0, 1.0);
        float pit = 1.0 - t * t * (3.0 - 2.0 * t);
        vec2 pit_slope = r2.yz * (6.0 * t * (1.0 - t) / 0.35);   // slope of the height -pit
        s.bump += u_grain * open * (0.055 * f1 * r1.yz + 0.06 * f2 * r2.yz) + pores * 0.04 * f2 * pit_slope;
        s.albedo *= 1.0 + u_grain * open * (0.05 * mottle + 0.03 * f1 * (r1.x - 0.5)) - pores * 0.04 * f2 * (pit - 0.14);
    }
}

// The shading normal with the wrinkles' height (rig units) applied as a bump on the surface of normal n at
// world position pos (Mikkelsen 2010, the surface gradient from screen-space derivatives).
vec3 wrinkle_normal(vec3 n, vec3 pos, float height) {
    vec3 dpdx = dFdx(pos), dpdy = dFdy(pos);
    vec3 r1 = cross(dpdy, n), r2 = cross(n, dpdx);
    float det = dot(dpdx, r1);
    vec3 grad = sign(det) * (dFdx(height) * r1 + dFdy(height) * r2);
    vec3 m = abs(det) * n - grad;
    float len2 = dot(m, m);
    return len2 > 1e-30 ? m * inversesqrt(len2) : n;
}
