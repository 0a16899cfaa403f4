// face-api's own pipeline timed in Node (tfjs wasm backend; Node gets the single-threaded wasm
// build, see tfjs-backend-wasm's WASM_HAS_MULTITHREAD_SUPPORT) on frames written by
// rubi-bench-faces, so both sides see exactly the same pixels. Usage:
//   node bench.mjs <job.json> <out.json>
// job.json: {"model_dir": ".../face-api", "input_size": 320, "score_threshold": 0.5,
//            "iterations": 10, "warmup": 2,
//            "frames": [{"id": "1", "raw": "f1.rgb", "width": 640, "height": 480}]}
// Each raw file holds width*height*3 bytes of RGB, rows top to bottom.
//
// The package computes its stages inside one chained task, so per-stage times come from four
// chains run round-robin on every iteration: D = detectAllFaces, DL = D.withFaceLandmarks(),
// DLE = DL.withFaceExpressions(), DLER = DLE.withFaceDescriptors(); landmarks = DL - D,
// expression = DLE - DL, identity = DLER - DLE (medians). End to end = DLER.
// out.json: {"backend", "tfjs", "frames": [{"id", "faces", "samples": {"D": [ms...], ...}}]}
import fs from 'node:fs';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const faceapi = require('@vladmandic/face-api/dist/face-api.node-wasm.js');

const tf = faceapi.tf;

function elapsedMs(t0) {
  return Number(process.hrtime.bigint() - t0) / 1e6;
}

async function main() {
  const [jobPath, outPath] = process.argv.slice(2);
  if (!jobPath || !outPath) throw new Error('usage: node bench.mjs <job.json> <out.json>');
  const job = JSON.parse(fs.readFileSync(jobPath, 'utf8'));
  await tf.setBackend(process.env.RUBI_TFJS_BACKEND || 'wasm');
  await tf.ready();
  for (const net of [faceapi.nets.tinyFaceDetector, faceapi.nets.faceLandmark68Net,
    faceapi.nets.faceExpressionNet, faceapi.nets.faceRecognitionNet]) {
    await net.loadFromDisk(job.model_dir);
  }
  const options = new faceapi.TinyFaceDetectorOptions({
    inputSize: job.input_size || 320,
    scoreThreshold: job.score_threshold || 0.5,
  });
  const chains = {
    D: (t) => faceapi.detectAllFaces(t, options),
    DL: (t) => faceapi.detectAllFaces(t, options).withFaceLandmarks(),
    DLE: (t) => faceapi.detectAllFaces(t, options).withFaceLandmarks().withFaceExpressions(),
    DLER: (t) => faceapi.detectAllFaces(t, options).withFaceLandmarks().withFaceExpressions()
      .withFaceDescriptors(),
  };
  const frames = [];
  for (const f of job.frames) {
    const buf = fs.readFileSync(f.raw);
    if (buf.length !== f.width * f.height * 3) {
      throw new Error(`${f.raw}: ${buf.length} bytes, expected ${f.width * f.height * 3}`);
    }
    const input = tf.tensor3d(Float32Array.from(buf), [f.height, f.width, 3], 'float32');
    const samples = { D: [], DL: [], DLE: [], DLER: [] };
    let faces = 0;
    for (let i = 0; i < (job.warmup ?? 2) + job.iterations; ++i) {
      for (const [name, run] of Object.entries(chains)) {
        const t0 = process.hrtime.bigint();
        const result = await run(input);
        const ms = elapsedMs(t0);
        if (name === 'DLER') faces = result.length;
        if (i >= (job.warmup ?? 2)) samples[name].push(ms);
      }
    }
    input.dispose();
    frames.push({ id: f.id, faces, samples });
  }
  fs.writeFileSync(outPath, JSON.stringify({ backend: tf.getBackend(), tfjs: tf.version_core,
    frames }));
}

main().catch((e) => {
  console.error(`bench.mjs: ${e.stack || e}`);
  process.exit(1);
});
