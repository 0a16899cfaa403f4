// Reference outputs of @vladmandic/face-api (tfjs wasm backend, one thread) for rubi's agreement
// test. Usage: node reference.mjs <job.json> <out.json>
//
// job.json: {"model_dir": ".../face-api",
//            "cases": [{"id": "...", "net": "expression"|"landmark68"|"landmark68tiny"|
//                       "recognition"|"tiny"|"ssd", "raw": "case.f32", "size": N,
//                       "input_size": 416, "score_threshold": 0.5}]}
// Each raw file holds N*N*3 little-endian float32: the already-preprocessed square RGB image in
// [0, 255], HWC order (exactly what the package's toBatchTensor() yields). Since the tensor is
// already square and of the net's size, the package does no padding or resizing of its own, so
// both sides see identical input floats. A case may instead give "height" and "width": then the
// raw file is a whole RGB image of that size and the package pads and resizes it itself (this
// checks rubi's preprocessing too).
//
// out.json: {"backend": "...", "results": [{"id", "net", "output": [...], ...}]} where output is
// the flat network output in the package's own (NHWC) order; detectors add "detections".
import fs from 'node:fs';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const faceapi = require('@vladmandic/face-api/dist/face-api.node-wasm.js');

const tf = faceapi.tf;

async function main() {
  const [jobPath, outPath] = process.argv.slice(2);
  if (!jobPath || !outPath) throw new Error('usage: node reference.mjs <job.json> <out.json>');
  const job = JSON.parse(fs.readFileSync(jobPath, 'utf8'));
  await tf.setBackend(process.env.RUBI_TFJS_BACKEND || 'wasm');
  await tf.ready();

  const nets = {
    expression: faceapi.nets.faceExpressionNet,
    landmark68: faceapi.nets.faceLandmark68Net,
    landmark68tiny: faceapi.nets.faceLandmark68TinyNet,
    recognition: faceapi.nets.faceRecognitionNet,
    tiny: faceapi.nets.tinyFaceDetector,
    ssd: faceapi.nets.ssdMobilenetv1,
  };
  const loaded = new Set();
  const results = [];
  for (const c of job.cases) {
    const net = nets[c.net];
    if (!net) throw new Error(`case ${c.id}: unknown net '${c.net}'`);
    if (!loaded.has(c.net)) {
      await net.loadFromDisk(job.model_dir);
      loaded.add(c.net);
    }
    const buf = fs.readFileSync(c.raw);
    const n = c.size;
    const h = c.height || n;
    const w = c.width || n;
    if (buf.length !== h * w * 3 * 4) {
      throw new Error(`case ${c.id}: ${c.raw} has ${buf.length} bytes, expected ${h * w * 12}`);
    }
    const data = new Float32Array(buf.buffer, buf.byteOffset, h * w * 3);
    const input = tf.tensor4d(data, [1, h, w, 3], 'float32');
    const r = { id: c.id, net: c.net };
    const t0 = process.hrtime.bigint();
    if (c.net === 'tiny') {
      const out = await net.forward(input, c.input_size || n);
      r.output = Array.from(await out.data());
      r.shape = out.shape;
      out.dispose();
      const dets = await net.locateFaces(input, {
        inputSize: c.input_size || n,
        scoreThreshold: c.score_threshold || 0.5,
      });
      r.detections = dets.map((d) => ({
        score: d.score, x: d.relativeBox.x, y: d.relativeBox.y,
        w: d.relativeBox.width, h: d.relativeBox.height,
      }));
    } else if (c.net === 'ssd') {
      const { boxes, scores } = net.forwardInput(await faceapi.toNetInput(input));
      r.boxes = Array.from(await boxes[0].data());
      r.output = Array.from(await scores[0].data());
      boxes.forEach((t) => t.dispose());
      scores.forEach((t) => t.dispose());
      const dets = await net.locateFaces(input, { minConfidence: c.score_threshold || 0.5 });
      r.detections = dets.map((d) => ({
        score: d.score, x: d.relativeBox.x, y: d.relativeBox.y,
        w: d.relativeBox.width, h: d.relativeBox.height,
      }));
    } else {
      const out = await net.forward(input);
      r.output = Array.from(await out.data());
      r.shape = out.shape;
      out.dispose();
    }
    r.ms = Number(process.hrtime.bigint() - t0) / 1e6;
    input.dispose();
    results.push(r);
  }
  fs.writeFileSync(outPath, JSON.stringify({ backend: tf.getBackend(), results }));
}

main().catch((e) => {
  console.error(`reference.mjs: ${e.stack || e}`);
  process.exit(1);
});
