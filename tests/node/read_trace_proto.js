// Reads a protobuf-encoded MCAP trace as Foxglove's app does and prints what it decoded as JSON.
//
// - @mcap/core's McapIndexedReader reads the file through its indexes, CRCs checked;
// - each channel's messages are decoded from the channel's own schema (a FileDescriptorSet)
//   with protobufjs, the way Foxglove's app does it (its parseProtobufSchema): the root type
//   from Root.fromDescriptor, google.protobuf.Timestamp / Duration read as {sec, nsec}, and
//   toObject(decode(bytes), {defaults: true}) for every message;
// - the foxglove.* channels' message types, and every message type they contain, are compared
//   field by field (name, number, type, repeated) with the .proto text @foxglove/schemas
//   generates from its own definitions.
//
// Usage: node read_trace_proto.js FILE.mcap   (exit 1 with a message on stderr if rejected)
"use strict";
const fs = require("node:fs/promises");
const { McapIndexedReader } = require("@mcap/core");
const { FileHandleReadable } = require("@mcap/nodejs");
const { loadDecompressHandlers } = require("@mcap/support");
const protobufjs = require("protobufjs");
const { FileDescriptorSet } = require("protobufjs/ext/descriptor");
const foxglove = require("@foxglove/schemas/internal");

function deserializer(schemaName, schemaData) {
  const root = protobufjs.Root.fromDescriptor(FileDescriptorSet.decode(schemaData));
  root.resolveAll();
  const type = root.lookupType(schemaName);
  const fixTime = (t) => {
    if (!t || !(t instanceof protobufjs.Type)) return;
    t.setup();
    const prev = t.toObject;
    t.toObject = (message, options) => {
      const result = prev.call(t, message, options);
      const { seconds, nanos } = result;
      if (typeof nanos !== "number") return result;
      return { sec: Number(seconds), nsec: nanos };
    };
  };
  fixTime(root.lookup(".google.protobuf.Timestamp"));
  fixTime(root.lookup(".google.protobuf.Duration"));
  return { type, decode: (data) => type.toObject(type.decode(data), { defaults: true }) };
}

// a type name as written in either place: the last component (a nested enum is "Level" in
// the generated .proto and "Log.Level" or ".foxglove.Log.Level" once resolved)
function shortType(name) {
  return String(name).split(".").pop();
}

// every message type reachable from `type` (itself included), by full name
function reachable(type, out = new Map()) {
  if (out.has(type.fullName)) return out;
  out.set(type.fullName, type);
  for (const f of type.fieldsArray) {
    if (f.resolvedType instanceof protobufjs.Type) reachable(f.resolvedType, out);
  }
  return out;
}

// differences between a message type from the file and @foxglove/schemas' generated .proto
function compareWithFoxglove(type) {
  const problems = [];
  for (const [fullName, t] of reachable(type)) {
    const short = fullName.replace(/^\.foxglove\./, "");
    if (!fullName.startsWith(".foxglove.")) continue; // google.protobuf.* are protobuf's own
    const schema = foxglove.foxgloveMessageSchemas[short];
    if (!schema) {
      problems.push(`${short}: not in @foxglove/schemas`);
      continue;
    }
    const enums = Object.values(foxglove.foxgloveEnumSchemas).filter((e) => e.parentSchemaName === short);
    const ref = protobufjs.parse(foxglove.generateProto(schema, enums), { keepCase: true }).root.lookupType(`foxglove.${short}`);
    const want = new Map(ref.fieldsArray.map((f) => [f.name, f]));
    const got = new Map(t.fieldsArray.map((f) => [f.name, f]));
    for (const [name, f] of want) {
      const g = got.get(name);
      if (!g) {
        problems.push(`${short}.${name}: missing`);
        continue;
      }
      const wt = shortType(f.type), gt = shortType(g.type);
      if (g.id !== f.id || gt !== wt || g.repeated !== f.repeated) {
        problems.push(`${short}.${name}: ${g.id} ${gt} ${g.repeated} against ${f.id} ${wt} ${f.repeated}`);
      }
    }
    for (const name of got.keys()) if (!want.has(name)) problems.push(`${short}.${name}: not in @foxglove/schemas`);
  }
  return problems;
}

function summarize(topic, obj) {
  if (!topic.startsWith("/scene/")) return obj;
  return {
    entities: obj.entities.map((e) => ({
      id: e.id, frame_id: e.frame_id, frame_locked: e.frame_locked, timestamp: e.timestamp,
      lifetime: e.lifetime, metadata: e.metadata, cubes: e.cubes.length, spheres: e.spheres.length,
      lines: e.lines.map((l) => ({ type: l.type, points: l.points.length, colors: l.colors.length,
                                    first: l.points[0] || null, last: l.points[l.points.length - 1] || null })),
      models: e.models.map((m) => ({ media_type: m.media_type, bytes: m.data.length,
                                     head: Buffer.from(m.data.subarray(0, 4)).toString("latin1") })),
    })),
  };
}

async function main(path) {
  const handle = await fs.open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileHandleReadable(handle),
      decompressHandlers: await loadDecompressHandlers(),
    });
    const decoders = new Map();
    const schemas = {};
    for (const ch of reader.channelsById.values()) {
      const sch = reader.schemasById.get(ch.schemaId);
      const d = deserializer(sch.name, sch.data);
      decoders.set(ch.id, d);
      schemas[ch.topic] = {
        name: sch.name, encoding: sch.encoding, message_encoding: ch.messageEncoding,
        foxglove_mismatches: sch.name.startsWith("foxglove.") ? compareWithFoxglove(d.type) : [],
      };
    }
    const topics = {};
    for (const ch of reader.channelsById.values()) topics[ch.topic] = { count: 0, log_times: [], messages: [] };
    let count = 0;
    for await (const msg of reader.readMessages({ validateCrcs: true })) {
      const ch = reader.channelsById.get(msg.channelId);
      const t = topics[ch.topic];
      t.count += 1;
      t.log_times.push(msg.logTime.toString());
      t.messages.push(summarize(ch.topic, decoders.get(msg.channelId).decode(msg.data)));
      count += 1;
    }
    process.stdout.write(JSON.stringify({ message_count: count, chunk_count: reader.chunkIndexes.length,
                                          schemas, topics }) + "\n");
  } finally {
    await handle.close();
  }
}

main(process.argv[2]).catch((err) => {
  process.stderr.write(`read_trace_proto: ${err && err.stack ? err.stack : err}\n`);
  process.exit(1);
});
