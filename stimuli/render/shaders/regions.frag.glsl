// Region pass (one sample per pixel): which named regions each pixel shows, and (compiled with MEASURE_TINT)
// what the tints added to its colour, so that every picture can report the mean colour of each region with
// and without its tint. surface.glsl is prepended. Without MEASURE_TINT the pass reads only the region
// weights and the material, and the linker drops every other varying: a lean pass for untinted frames. The
// colour pass shades each pixel at its centre, as this pass does, so inside a region the two agree exactly.

in vec3 v_world;
in vec3 v_normal;
in vec3 v_rest;
flat in int v_material;
in float v_cavity;
in float v_inner;
in vec4 v_tint;
in float v_lid;
in vec4 v_regions0;
in vec4 v_regions1;
in vec4 v_regions2;

layout(location = 0) out uint f_regions;      // bit r set: the pixel lies inside region r (weight > 0.5)
layout(location = 1) out vec4 f_tint_added;   // linear colour the tints added here (rgb), 1 = face pixel

void main() {
    uint bits = 0u;
    for (int r = 0; r < 4; ++r) {
        if (v_regions0[r] > 0.5) bits |= 1u << uint(r);
        if (v_regions1[r] > 0.5) bits |= 1u << uint(r + 4);
        if (v_regions2[r] > 0.5) bits |= 1u << uint(r + 8);
    }
    f_regions = v_material == SKIN ? bits : (v_material == EYE ? (1u << 15) : 0u);
    vec3 added = vec3(0.0);
#ifdef MEASURE_TINT
    // a pixel no tint reaches gains nothing (delta times a zero weight): only the tints' falloff is shaded
    if (v_material == SKIN && any(greaterThan(v_tint, vec4(0.0)))) {
        Surface s = surface_at(SKIN, v_rest, v_cavity, v_inner, v_tint, v_lid);
        vec3 n = surface_normal(s, normalize(v_normal), u_model_rotation);
        vec3 delta = v_tint.x * u_tint_delta[0] + v_tint.y * u_tint_delta[1] + v_tint.z * u_tint_delta[2]
                     + v_tint.w * u_tint_delta[3];
        added = s.tint_share * delta * diffuse_light(n, s.wrap, s.occlusion);
    }
#endif
    f_tint_added = vec4(added, 1.0);
}
