// face-api's own full pipeline on whole frames, for rubi's end-to-end agreement test
// (tests/unit/faceapi_end_to_end_test.cc). Usage: node end_to_end.mjs <job.json> <out.json>
//
// job.json: {"model_dir": ".../face-api", "input_size": 320, "score_threshold": 0.5,
//            "frames": [{"id": "...", "raw": "f.rgb", "width": W, "height": H}]}
// Each raw file holds W*H*3 bytes of RGB, rows top to bottom; it becomes a float32 tensor
// [H, W, 3] with the byte values (the C++ side reads the very same bytes), so no image decoder
// stands between the two pipelines.
//
// Every frame runs detectAllFaces(tensor, TinyFaceDetectorOptions) .withFaceLandmarks()
// .withFaceDescriptors().withFaceExpressions() on the tfjs backend named by RUBI_TFJS_BACKEND
// (default cpu). out.json: {"backend", "frames": [{"id", "faces": [{"score", "box": [x, y, w, h],
// "landmarks": [x0, y0, ...], "descriptor": [...], "expressions": [7, the net's label order],
// "aligned_box", "dlib_box"}]}]} - the last two are the crops of the expression and recognition
// stages in frame pixels (before clipping), for diagnosing a disagreement.
import fs from 'node:fs';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const faceapi = require('@vladmandic/face-api/dist/face-api.node-wasm.js');

const tf = faceapi.tf;
const kLabels = ['neutral', 'happy', 'sad', 'angry', 'fearful', 'disgusted', 'surprised'];

function boxArray(b) {
  return [b.x, b.y, b.width, b.height];
}

async function main() {
  const [jobPath, outPath] = process.argv.slice(2);
  if (!jobPath || !outPath) throw new Error('usage: node end_to_end.mjs <job.json> <out.json>');
  const job = JSON.parse(fs.readFileSync(jobPath, 'utf8'));
  await tf.setBackend(process.env.RUBI_TFJS_BACKEND || 'cpu');
  await tf.ready();
  for (const net of [faceapi.nets.tinyFaceDetector, faceapi.nets.faceLandmark68Net,
    faceapi.nets.faceExpressionNet, faceapi.nets.faceRecognitionNet]) {
    await net.loadFromDisk(job.model_dir);
  }
  const options = new faceapi.TinyFaceDetectorOptions({
    inputSize: job.input_size || 320,
    scoreThreshold: job.score_threshold || 0.5,
  });
  const frames = [];
  for (const f of job.frames) {
    const buf = fs.readFileSync(f.raw);
    if (buf.length !== f.width * f.height * 3) {
      throw new Error(`${f.raw}: ${buf.length} bytes, expected ${f.width * f.height * 3}`);
    }
    const input = tf.tensor3d(Float32Array.from(buf), [f.height, f.width, 3], 'float32');
    const results = await faceapi.detectAllFaces(input, options).withFaceLandmarks()
      .withFaceDescriptors().withFaceExpressions();
    input.dispose();
    frames.push({
      id: f.id,
      faces: results.map((r) => ({
        score: r.detection.score,
        box: boxArray(r.detection.box),
        landmarks: r.landmarks.positions.flatMap((p) => [p.x, p.y]),
        descriptor: Array.from(r.descriptor),
        expressions: kLabels.map((k) => r.expressions[k]),
        aligned_box: boxArray(r.alignedRect.box),
        dlib_box: boxArray(r.landmarks.align(null, { useDlibAlignment: true })),
      })),
    });
  }
  fs.writeFileSync(outPath, JSON.stringify({ backend: tf.getBackend(), frames }));
}

main().catch((e) => {
  console.error(`end_to_end.mjs: ${e.stack || e}`);
  process.exit(1);
});
