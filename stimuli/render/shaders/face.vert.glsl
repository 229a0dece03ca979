// Face vertex stage, shared by the colour and region passes (for the region pass of tinted frames,
// compiled with MEASURE_TINT, surface.glsl is prepended). The deformed position and normal change per
// frame; the neutral ("rest") position, the material (flat: eyes, teeth and tongue are separate meshes)
// and the soft weights (mouth cavity, inner lips, tints, eyelids, regions, skin regions), the UV and the
// wrinkle folds each vertex carries are static and drive the procedural surface and the wrinkle maps, so that
// eyebrows, lips, irises and folds stay attached to the skin as it moves.

uniform mat4 u_model;
uniform mat4 u_view;
uniform mat4 u_proj;

in vec3 in_pos;
in vec3 in_normal;
in vec3 in_rest;
in float in_material;
in float in_inner;
in float in_cavity;
in vec4 in_tint;
in float in_lid;
in vec2 in_card;
in vec2 in_uv;
in vec4 in_owner;       // per wrinkle channel: 1 + the fold whose marks this vertex carries, 0 for none
in vec2 in_skin;        // T-zone weight, pore strength
#ifdef REGION_PASS
in vec4 in_regions0;
in vec4 in_regions1;
in vec4 in_regions2;
out vec4 v_regions0;
out vec4 v_regions1;
out vec4 v_regions2;
#endif
#ifdef MEASURE_TINT
out vec3 v_tint_light;   // the tints' albedo change times the diffuse light, at this vertex
#endif

out vec3 v_world;
out vec3 v_normal;
out vec3 v_rest;
flat out int v_material;
out float v_cavity;
out float v_inner;
out vec4 v_tint;
out float v_lid;
out vec2 v_card;
out vec2 v_uv;
out vec4 v_wrinkle;
out vec2 v_skin;

#ifndef REGION_PASS
const int MAX_FOLDS = 16;
uniform float u_fold_l[MAX_FOLDS];   // per fold (index 0: none): its weight on the subject's left times its
uniform float u_fold_r[MAX_FOLDS];   // channel's height scale; and on the right
#endif

void main() {
    vec4 world = u_model * vec4(in_pos, 1.0);
    v_world = world.xyz;
    v_normal = mat3(u_model) * in_normal;   // the model matrix is a rotation plus translation
    v_rest = in_rest;
    v_material = int(in_material + 0.5);
    v_cavity = in_cavity;
    v_inner = in_inner;
    v_tint = in_tint;
    v_lid = in_lid;
    v_card = in_card;
    v_uv = in_uv;
    v_skin = in_skin;
#ifndef REGION_PASS
    // each vertex takes, per channel, the weight of the fold it carries on its side of the face (blended over
    // the midline so that a fold across it has no step)
    ivec4 o = ivec4(in_owner + 0.5);
    vec4 wl = vec4(u_fold_l[o.x], u_fold_l[o.y], u_fold_l[o.z], u_fold_l[o.w]);
    vec4 wr = vec4(u_fold_r[o.x], u_fold_r[o.y], u_fold_r[o.z], u_fold_r[o.w]);
    v_wrinkle = mix(wr, wl, smoothstep(-0.04, 0.04, in_rest.x));
#else
    v_wrinkle = vec4(0.0);
#endif
#ifdef REGION_PASS
    v_regions0 = in_regions0;
    v_regions1 = in_regions1;
    v_regions2 = in_regions2;
#endif
#ifdef MEASURE_TINT
    // what the tints add, shaded per vertex: the diffuse light and the tints' weights are smooth over the
    // skin; what is not (brow hair, the cavity's edge) the region pass's fragments apply as tint_share. The
    // geometric normal stands in for the grain-tilted one: the grain's small tilts average out over a region,
    // so its noise is not evaluated per vertex (bench/README.md has what that changes and saves)
    v_tint_light = vec3(0.0);
    if (v_material == SKIN && any(greaterThan(in_tint, vec4(0.0)))) {
        vec3 delta = in_tint.x * u_tint_delta[0] + in_tint.y * u_tint_delta[1] + in_tint.z * u_tint_delta[2]
                     + in_tint.w * u_tint_delta[3];
        v_tint_light = delta * diffuse_light(normalize(v_normal), SKIN_WRAP, skin_occlusion(in_inner, in_cavity));
    }
#endif
    gl_Position = u_proj * u_view * world;
}
