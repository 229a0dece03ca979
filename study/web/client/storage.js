// JSON values in localStorage, with a copy of each kept in memory for when localStorage cannot be used
// (a private window, a full quota, storage switched off).

/**
 * A `{get, set}` store of JSON values. `storage()` returns the Storage to use (`() => window.localStorage`);
 * it is called on every access, inside the try, since merely reading `window.localStorage` throws where
 * storage is blocked. `get` falls back to the memory copy only when the Storage throws.
 */
export function jsonStore(storage, log = console) {
  const memory = new Map();
  return {
    get(key) {
      try {
        const raw = storage().getItem(key);
        return raw === null ? null : JSON.parse(raw);
      } catch (e) {
        return memory.has(key) ? JSON.parse(memory.get(key)) : null;
      }
    },
    set(key, value) {
      const raw = JSON.stringify(value);
      memory.set(key, raw);
      try {
        storage().setItem(key, raw);
      } catch (e) {
        log.warn("facsim: localStorage unavailable, keeping", key, "in memory only", e);
      }
    },
  };
}
