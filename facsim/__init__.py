"""facsim, the application: the command line and the work that spans the three packages.

The packages are layered: :mod:`stimuli` (faces and their pictures) below :mod:`study` (the presentation app)
below :mod:`analysis` (the scores), each importing only those beneath it. This package sits on top and is the
only one that imports all three:

* :mod:`facsim.cli` -- the ``facsim`` command line (every package's sub-commands);
* :mod:`facsim.simulation` -- simulated participants through the real study server and browser client;
* :mod:`facsim.demo` -- the whole pipeline end to end (``facsim demo``);
* :mod:`facsim.commands` -- ``facsim simulate`` and ``facsim demo``.
"""
