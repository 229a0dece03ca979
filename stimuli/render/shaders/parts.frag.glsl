// Part pass (one sample per pixel, for checks and masks): which part of the face each pixel shows, as a code
// of stimuli.render.parts.PART_NAMES (0 is the background). surface.glsl and parts.glsl are prepended.
// Skin inside an eyeball's sphere is the eye socket's inside (what a gap between lid and eyeball would show);
// skin with the cavity's weight is the mouth's inside; a lash counts where it covers most of the pixel.

in vec3 v_world;
in vec3 v_rest;
flat in int v_material;
in float v_cavity;
in vec2 v_card;

uniform float u_eye_radius[2];

layout(location = 0) out uint f_part;

const uint P_SKIN = 1u, P_EYE = 2u, P_TEETH = 3u, P_TONGUE = 4u, P_MOUTH = 5u, P_LASH = 6u, P_SOCKET = 7u;

void main() {
    if (v_material == LASH && lash_cover(v_card, u_eye_closed[v_rest.x > 0.0 ? 0 : 1]) < 0.5) discard;
    if (v_material == TEETH) {
        bool keep;
        teeth_part(v_card, keep);
        if (!keep) discard;
    }
    uint code = P_SKIN;
    if (v_material == EYE) code = P_EYE;
    else if (v_material == TEETH) code = P_TEETH;
    else if (v_material == TONGUE) code = P_TONGUE;
    else if (v_material == LASH) code = P_LASH;
    else if (v_cavity > 0.5) code = P_MOUTH;
    else {
        for (int k = 0; k < 2; ++k)
            if (distance(v_world, u_eye_world[k]) < u_eye_radius[k] - 0.004) code = P_SOCKET;
    }
    f_part = code;
}
