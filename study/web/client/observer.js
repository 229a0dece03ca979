// The observer hook (simulation only): the answers of a simulated participant, chosen outside the page by
// `window.facsimObserver` (see boot.js for the answers' shape).

/** The observer's answer for `node` in `answers` (node index -> answer), or null (no hook, or left out). */
export function observation(answers, node) {
  return answers && Object.prototype.hasOwnProperty.call(answers, String(node.index))
    ? answers[String(node.index)]
    : null;
}

const isMs = (x) => typeof x === "number" && Number.isFinite(x) && x >= 0;

/** Check what window.facsimObserver returned against the plan's nodes; throws on a malformed answer. */
export function checkObserved(answers, nodes) {
  if (!answers || typeof answers !== "object" || Array.isArray(answers)) {
    throw new Error("window.facsimObserver must return an object of answers by node index");
  }
  const byIndex = new Map(nodes.map((n) => [String(n.index), n]));
  for (const key of Object.keys(answers)) {
    const node = byIndex.get(key);
    const a = answers[key];
    const bad = (why) => {
      throw new Error(`window.facsimObserver: the answer to node ${key} ${why}`);
    };
    if (!node) bad("names no node of the plan");
    if (!a || typeof a !== "object") bad("is not an object");
    if (node.kind === "demographics") {
      if (!a.responses || typeof a.responses !== "object") bad("lacks its responses");
      continue;
    }
    if (node.kind !== "trial") bad(`is for a ${node.kind} node, which takes no observer answer`);
    const n = (node.choices || []).length;
    if (typeof a.choice !== "number" || a.choice % 1 !== 0 || a.choice < 0 || a.choice >= n) {
      bad(`has choice ${JSON.stringify(a.choice)}; it must be a button index 0..${n - 1}`);
    }
    if (!isMs(a.rt)) bad(`has rt ${JSON.stringify(a.rt)}; it must be a number of ms >= 0`);
    for (const r of node.ratings || []) {
      const v = a.ratings ? a.ratings[r.name] : undefined;
      if (typeof v !== "number" || !Number.isFinite(v) || v < r.min || v > r.max) {
        bad(`has rating ${r.name} = ${JSON.stringify(v)}; it must lie in ${r.min}..${r.max}`);
      }
      if (a.rating_rts && a.rating_rts[r.name] !== undefined && !isMs(a.rating_rts[r.name])) {
        bad(`has a rating rt for ${r.name} that is not a number of ms >= 0`);
      }
    }
    if (a.free_text !== undefined && a.free_text !== null && typeof a.free_text !== "string") {
      bad("has free_text that is neither a string nor null");
    }
  }
  return answers;
}

/** A plugin's `simulation_options`: `{data}`, with the rating's rt when the observer gave one. */
export function simulationData(data, rt) {
  if (typeof rt === "number") data.rt = rt;
  return { data };
}
