// Prints, as JSON, the final state hash (16 hex digits) of the oracle
// episodes of seeds 0..N for every task, computed by the wasm build.
// Usage: node episode_hashes.mjs MODULE.wasm N TASKS
import { readFileSync } from "node:fs";

const [wasmPath, n, tasks] = process.argv.slice(2);
// The library links wasm-bindgen glue (burn's getrandom seeds come from JS
// in the browser); the world never calls it, so every import is a stub that
// fails loudly if it ever is.
const module = await WebAssembly.compile(readFileSync(wasmPath));
const imports = {};
for (const { module: m, name, kind } of WebAssembly.Module.imports(module)) {
  if (kind !== "function") throw new Error(`unexpected ${kind} import ${m}.${name}`);
  imports[m] ??= {};
  imports[m][name] = () => { throw new Error(`wasm called the host import ${m}.${name}`); };
}
const instance = await WebAssembly.instantiate(module, imports);
const hash = instance.exports.dqrm_episode_hash;
const out = [];
for (let task = 0; task < Number(tasks); task++) {
  for (let seed = 0n; seed < BigInt(n); seed++) {
    const h = BigInt.asUintN(64, hash(task, seed));
    out.push({ task, seed: Number(seed), hash: h.toString(16).padStart(16, "0") });
  }
}
console.log(JSON.stringify(out));
