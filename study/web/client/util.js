// Small helpers shared by the client's modules: HTML escaping, numbers as records store them, text limits.

export const FREE_TEXT_MAX = 5000;
export const SHORT_MAX = 200;
export const BLANK_IMAGE = "data:image/gif;base64,R0lGODlhAQABAIAAAAAAAP///yH5BAEAAAAALAAAAAABAAEAAAIBRAA7";

export function esc(value) {
  return String(value ?? "")
    .replace(/&/g, "&amp;")
    .replace(/</g, "&lt;")
    .replace(/>/g, "&gt;")
    .replace(/"/g, "&quot;")
    .replace(/'/g, "&#39;");
}

/** Plain text as HTML paragraphs: blank lines separate paragraphs, single newlines break lines. */
export function textHtml(text) {
  return String(text || "")
    .split(/\n\s*\n/)
    .filter((p) => p.trim() !== "")
    .map((p) => `<p>${esc(p.trim()).replace(/\n/g, "<br>")}</p>`)
    .join("");
}

/** `x` when it is a finite number, else null. */
export function finite(x) {
  return typeof x === "number" && Number.isFinite(x) ? x : null;
}

/** `x` rounded to 3 decimals (null and undefined give null). */
export function round3(x) {
  return x === null || x === undefined ? null : Math.round(x * 1000) / 1000;
}

/** The control characters the server refuses in any text (all but tab, newline and carriage return). */
export const CONTROLS = /[\u0000-\u0008\u000b\u000c\u000e-\u001f\u007f-\u009f]/g;

/** `x` as a string without CONTROLS, of at most `max` characters (null and undefined give null). */
export function plainText(x, max) {
  return x === null || x === undefined ? null : String(x).replace(CONTROLS, "").slice(0, max);
}

/** `x` as a string of at most SHORT_MAX characters, without CONTROLS (null and undefined give null). */
export function shortText(x) {
  return plainText(x, SHORT_MAX);
}

export function median(values) {
  if (!values.length) return null;
  const s = [...values].sort((a, b) => a - b);
  const m = s.length >> 1;
  return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
}

/** The length of `text` in UTF-8 bytes. */
export function byteLength(text) {
  return new TextEncoder().encode(text).length;
}

export function sleep(ms) {
  return new Promise((resolve) => setTimeout(resolve, ms));
}
