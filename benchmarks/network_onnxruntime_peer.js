#!/usr/bin/node
// ONNX Runtime (CPU) peer of dlf-bench-network: times the graph exported by
// network_onnx_export.py (docs/benchmarking-onnxruntime.md).
//
//   node network_onnxruntime_peer.js --model DIR/dlf.onnx [--threads N] [--warmup 2] [--runs R]
//                                    [--check] [--ort_dir DIR]
//   node network_onnxruntime_peer.js --version [--ort_dir DIR]
//
// Prints one line "RUN <seconds>" per timed pass (after the warm-up passes), as
// network_torch_peer.py does, then "RSS_MB <peak resident MB of this process>". --check first
// compares the outputs for the exported input (DIR/dlf.input.f32) with the PyTorch reference
// (DIR/dlf.ref.f32) and prints "CHECK max_abs_diff=<x> max_rel=<y>" (rel: per output, the largest
// difference over the largest reference magnitude); it exits 1 if max_rel exceeds 1e-4.
// onnxruntime-node is loaded from --ort_dir, else $DLF_ORT_DIR, else
// $HOME/.cache/dlf/onnxruntime-node/node_modules (scripts/install-onnxruntime.sh); where it is
// missing the peer prints one "SKIPPED: ..." line and exits 77. --version only prints
// "ONNXRUNTIME <version>" (dlf-bench-network's probe before it exports the graph).
//
// Session settings: intra-op threads = --threads, inter-op threads 1 (sequential execution),
// graph optimisation level "all"; the rest are ONNX Runtime's defaults (spinning thread pool,
// memory arena, memory pattern), which were its best settings on this graph.
'use strict';
const fs = require('fs');
const os = require('os');
const path = require('path');

const SKIPPED = 77;
const MAX_REL = 1e-4;

function parseArgs(argv) {
  const a = {model: '', threads: 1, warmup: 2, runs: 3, check: false, version: false,
             ort_dir: process.env.DLF_ORT_DIR ||
                 path.join(os.homedir(), '.cache', 'dlf', 'onnxruntime-node', 'node_modules')};
  for (let i = 0; i < argv.length; ++i) {
    const m = /^--([a-z_]+)(?:=(.*))?$/.exec(argv[i]);
    if (!m || !(m[1] in a)) throw new Error(`unknown argument ${argv[i]}`);
    const key = m[1];
    if (typeof a[key] === 'boolean') { a[key] = true; continue; }
    const v = m[2] !== undefined ? m[2] : argv[++i];
    if (v === undefined) throw new Error(`--${key} needs a value`);
    a[key] = typeof a[key] === 'number' ? Number(v) : v;
  }
  if (!a.model && !a.version) throw new Error('--model is required');
  return a;
}

function loadOrt(dir) {
  const where = path.join(dir, 'onnxruntime-node');
  const install = 'install: scripts/install-onnxruntime.sh';
  if (!fs.existsSync(path.join(where, 'package.json'))) {
    console.log(`SKIPPED: onnxruntime-node not found in ${dir} (${install})`);
    process.exit(SKIPPED);
  }
  try {
    return require(where);
  } catch (e) {
    const msg = String(e.message).split('\n')[0];
    console.log(`SKIPPED: onnxruntime-node in ${dir} failed to load: ${msg} (${install})`);
    process.exit(SKIPPED);
  }
}

function readF32(file) {
  const b = fs.readFileSync(file);
  return new Float32Array(b.buffer, b.byteOffset, b.length / 4);
}

function check(outputs, meta, refFile) {
  const ref = readF32(refFile);
  let off = 0, maxAbs = 0, maxRel = 0;
  for (const o of meta.outputs) {
    const got = outputs[o.name].data;
    const n = o.shape.reduce((x, y) => x * y, 1);
    if (got.length !== n) throw new Error(`output ${o.name}: ${got.length} values, expected ${n}`);
    let err = 0, mag = 0;
    for (let i = 0; i < n; ++i) {
      err = Math.max(err, Math.abs(got[i] - ref[off + i]));
      mag = Math.max(mag, Math.abs(ref[off + i]));
    }
    off += n;
    maxAbs = Math.max(maxAbs, err);
    maxRel = Math.max(maxRel, err / Math.max(mag, 1e-30));
  }
  if (off !== ref.length) throw new Error(`${refFile}: ${ref.length} values, expected ${off}`);
  console.log(`CHECK max_abs_diff=${maxAbs.toExponential(3)} max_rel=${maxRel.toExponential(3)}` +
              (maxRel <= MAX_REL ? ' OK' : ' FAIL'));
  return maxRel <= MAX_REL;
}

async function main() {
  const a = parseArgs(process.argv.slice(2));
  const ort = loadOrt(a.ort_dir);
  if (a.version) {
    console.log(`ONNXRUNTIME ${ort.env.versions ? ort.env.versions.node : 'unknown'}`);
    return;
  }
  const stem = a.model.replace(/\.onnx$/, '');
  const meta = JSON.parse(fs.readFileSync(stem + '.json', 'utf8'));
  const session = await ort.InferenceSession.create(a.model, {
    executionProviders: ['cpu'],
    intraOpNumThreads: a.threads,
    interOpNumThreads: 1,
    executionMode: 'sequential',
    graphOptimizationLevel: 'all',
  });
  const input = new ort.Tensor('float32', readF32(stem + '.input.f32'), meta.input.shape);
  const feeds = {[meta.input.name]: input};
  let ok = true;
  if (a.check) ok = check(await session.run(feeds), meta, stem + '.ref.f32');
  for (let i = 0; i < a.warmup; ++i) await session.run(feeds);
  for (let i = 0; i < a.runs; ++i) {
    const t0 = process.hrtime.bigint();
    await session.run(feeds);
    console.log(`RUN ${(Number(process.hrtime.bigint() - t0) * 1e-9).toFixed(6)}`);
  }
  console.log(`RSS_MB ${(process.resourceUsage().maxRSS / 1024).toFixed(1)}`);
  await session.release();
  process.exitCode = ok ? 0 : 1;
}

main().catch((e) => {
  console.error(`network_onnxruntime_peer: ${e.message}`);
  process.exit(1);
});
