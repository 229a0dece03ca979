"""Where a rig is checked before a study: the AU atlas, every AU the rig shows next to neutral, measured.

* :mod:`stimuli.atlas.rows` -- which AUs, sides and intensities an atlas shows, and the codes it cannot (light:
  no OpenGL);
* :mod:`stimuli.atlas.difference` -- difference maps against neutral, and where on the face they change;
* :mod:`stimuli.atlas.sheet` -- heat maps and the contact sheet;
* :mod:`stimuli.atlas.page` -- the HTML page;
* :mod:`stimuli.atlas.build` -- :func:`~stimuli.atlas.build.make_atlas`: the folder, drawn with one renderer.

``facsim au atlas -o DIR`` (:mod:`stimuli.commands`) runs ``make_atlas``. Import from the modules: this package
imports nothing, so that its light parts do not pull in the renderer.
"""
