// Every node kind the client can run, and the record fields each declares (see nodes.js for the shape).

import { browserCheck, consent, demographics, fullscreen, instructions, pause, preload } from "./nodes.js";
import { trial } from "./trial.js";

/** kind -> builder, for every kind of plan node the client runs (`end` is the page's own: boot.js). */
export const BUILDERS = Object.fromEntries(
  [consent, browserCheck, fullscreen, instructions, demographics, preload, trial, pause].map((b) => [b.kind, b])
);

/** kind -> the fields of the record that kind writes ({} for a kind that records nothing). */
export const FIELDS = Object.fromEntries(Object.values(BUILDERS).map((b) => [b.kind, b.fields]));
