// The text limits the client applies before it records what a participant typed (study/web/client/util.js).

import assert from "node:assert/strict";
import { test } from "node:test";

import { plainText, shortText, SHORT_MAX } from "../../study/web/client/util.js";

test("control characters the server refuses are removed; tab, newline and carriage return stay", () => {
  assert.equal(plainText("a\u0000b\u001b[31mc\u007fd\u0085e", 100), "ab[31mcde");
  assert.equal(plainText("one\ttwo\r\nthree", 100), "one\ttwo\r\nthree");
});

test("text is cut to its limit after the controls are removed; null stays null", () => {
  assert.equal(plainText("\u0000abcdef", 3), "abc");
  assert.equal(shortText("x".repeat(SHORT_MAX + 5)).length, SHORT_MAX);
  assert.equal(plainText(null, 5), null);
  assert.equal(shortText(undefined), null);
  assert.equal(plainText(42, 5), "42");
});
