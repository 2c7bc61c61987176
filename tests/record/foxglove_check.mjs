// Reads an MCAP log with Foxglove's own TypeScript reader (@mcap/core, CRCs validated) and prints, as JSON,
// what Foxglove's 3D panel would get: the URDF (attachment and /robot_description, parsed as XML), the child
// frames of every /tf message, and the SceneUpdate topics with their entity ids and the primitive kinds each
// entity was drawn with.
// Usage: node foxglove_check.mjs NODE_MODULES_DIR LOG.mcap
import { createRequire } from "node:module";
import { readFileSync } from "node:fs";
import path from "node:path";

const [modules, logPath] = process.argv.slice(2);
const require = createRequire(path.join(path.resolve(modules), "noop.js"));
const { McapStreamReader } = require("@mcap/core");
const { decompress } = require("fzstd");
const { DOMParser } = require("@xmldom/xmldom");

const reader = new McapStreamReader({
  validateCrcs: true,
  decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
});
reader.append(readFileSync(logPath));
const schemas = new Map();
const channels = new Map();
const attachments = {};
const topics = {};
const tfFrames = [];
const sceneIds = {};
const sceneKinds = {};
const PRIMITIVES = ["arrows", "cubes", "spheres", "cylinders", "lines"];
let firstLogTimeNs = null;
let urdfMessage = null;
const decoder = new TextDecoder();
for (let record; (record = reader.nextRecord()); ) {
  if (record.type === "Schema") schemas.set(record.id, record.name);
  else if (record.type === "Channel") channels.set(record.id, { topic: record.topic, schema: schemas.get(record.schemaId) });
  else if (record.type === "Attachment") attachments[record.name] = decoder.decode(record.data);
  else if (record.type === "Message") {
    const channel = channels.get(record.channelId);
    const msg = JSON.parse(decoder.decode(record.data));
    topics[channel.topic] ??= { schema: channel.schema, count: 0 };
    topics[channel.topic].count += 1;
    if (firstLogTimeNs === null || record.logTime < firstLogTimeNs) firstLogTimeNs = record.logTime;
    if (channel.topic === "/robot_description") urdfMessage = msg.data;
    if (channel.schema === "foxglove.FrameTransforms") {
      tfFrames.push(msg.transforms.map((t) => [t.parent_frame_id, t.child_frame_id, t.timestamp.sec]));
    }
    if (channel.schema === "foxglove.SceneUpdate") {
      sceneIds[channel.topic] ??= new Set();
      sceneKinds[channel.topic] ??= {};
      for (const entity of msg.entities) {
        sceneIds[channel.topic].add(entity.id);
        sceneKinds[channel.topic][entity.id] ??= new Set();
        for (const kind of PRIMITIVES) if (entity[kind]?.length) sceneKinds[channel.topic][entity.id].add(kind);
      }
    }
  }
}

function parseUrdf(text) {
  const errors = [];
  const doc = new DOMParser({ onError: (level, message) => errors.push(`${level}: ${message}`) })
    .parseFromString(text, "text/xml");
  const names = (tag) => Array.from(doc.getElementsByTagName(tag)).map((e) => e.getAttribute("name"));
  return { errors, robot: doc.documentElement.getAttribute("name"), links: names("link"), joints: names("joint") };
}

const urdf = attachments["robot.urdf"];
console.log(JSON.stringify({
  attachments: Object.keys(attachments),
  urdf: urdf === undefined ? null : parseUrdf(urdf),
  urdf_topic_matches_attachment: urdfMessage !== null && urdfMessage === urdf,
  topics,
  first_log_time_ns: firstLogTimeNs === null ? null : firstLogTimeNs.toString(),
  tf: tfFrames,
  scene_ids: Object.fromEntries(Object.entries(sceneIds).map(([topic, ids]) => [topic, [...ids].sort()])),
  scene_kinds: Object.fromEntries(Object.entries(sceneKinds).map(([topic, byId]) => [topic,
    Object.fromEntries(Object.entries(byId).map(([id, kinds]) => [id, [...kinds].sort()]))])),
}));
