"""facsim.study: the presentation app, from protocol to durable ratings.

Where a click becomes a stored row:

* :mod:`study.catalogue` -- the stimulus set as participants may see it: metadata-free copies of the images
  under opaque content-hash URLs, and the mask image;
* :mod:`study.plan` -- the protocol's ``[presentation]``, ``[responses]`` and ``[recruitment]`` tables expanded
  into one plan per participant (consent, instructions, practice, trials, attention checks, breaks) from a
  logged seed, and the least-filled condition for a new participant;
* :mod:`study.store` -- SQLAlchemy Core tables of sessions and records, SQLite (WAL) or PostgreSQL, with group
  commit: a record is acknowledged only once it is durable;
* :mod:`study.server` -- the Starlette app: the participant API, the stimulus files, the pages, the
  experimenter dashboard, and the security around them;
* ``study/web/`` -- the browser client: jsPsych 8 and its stock plugins from npm (``npm ci``), and
  the ES modules of ``client/``, which map plan nodes onto those plugins and keep an outbox of unsent records;
* :mod:`study.export` -- the tidy table, the raw records and the Psych-DS layout;
* :mod:`study.commands` -- ``facsim serve`` and ``facsim export``;
* :mod:`study.clock` -- the clocks the store, the session cache and the export read (a test drives its own).
"""
