// Read an (uncompressed) MCAP with @mcap/core and check every message of a channel whose schema
// is one of Foxglove's against @foxglove/schemas' own JSON schema (a small validator for the
// keywords those schemas use: type, properties, required, items, oneOf/const, minimum/maximum).
// usage: node validate_foxglove.js FILE.mcap   → prints one JSON line {messages, checked, errors}
const fs = require("fs");
const { McapStreamReader } = require("@mcap/core");
const schemas = require("@foxglove/schemas/jsonschema");

function check(value, schema, path, errors) {
  if (errors.length > 20) return;
  if (schema.oneOf) {
    if (!schema.oneOf.some((s) => s.const === undefined || s.const === value))
      errors.push(`${path}: ${JSON.stringify(value)} is none of the allowed values`);
    return;
  }
  const t = schema.type;
  if (t === "object") {
    if (typeof value !== "object" || value === null || Array.isArray(value))
      return errors.push(`${path}: expected an object`);
    for (const r of schema.required || []) if (!(r in value)) errors.push(`${path}: missing ${r}`);
    for (const [k, s] of Object.entries(schema.properties || {}))
      if (k in value) check(value[k], s, `${path}.${k}`, errors);
  } else if (t === "array") {
    if (!Array.isArray(value)) return errors.push(`${path}: expected an array`);
    value.forEach((v, i) => check(v, schema.items || {}, `${path}[${i}]`, errors));
  } else if (t === "number" || t === "integer") {
    if (typeof value !== "number" || !isFinite(value)) return errors.push(`${path}: expected a number`);
    if (t === "integer" && !Number.isInteger(value)) errors.push(`${path}: expected an integer`);
    if (schema.minimum !== undefined && value < schema.minimum) errors.push(`${path}: below minimum`);
    if (schema.maximum !== undefined && value > schema.maximum) errors.push(`${path}: above maximum`);
  } else if (t === "string") {
    if (typeof value !== "string") errors.push(`${path}: expected a string`);
  } else if (t === "boolean") {
    if (typeof value !== "boolean") errors.push(`${path}: expected a boolean`);
  }
}

const reader = new McapStreamReader();
reader.append(fs.readFileSync(process.argv[2]));
const schemaOf = new Map(), channelSchema = new Map();
let messages = 0, checked = 0;
const errors = [];
for (let rec; (rec = reader.nextRecord()); ) {
  if (rec.type === "Schema") schemaOf.set(rec.id, rec);
  else if (rec.type === "Channel") channelSchema.set(rec.id, schemaOf.get(rec.schemaId));
  else if (rec.type === "Message") {
    messages++;
    const s = channelSchema.get(rec.channelId);
    const name = s && s.name.startsWith("foxglove.") ? s.name.slice(9) : null;
    if (!name) continue;
    const theirs = schemas[name];
    const ours = JSON.parse(new TextDecoder().decode(s.data));
    if (!theirs) { errors.push(`unknown Foxglove schema ${s.name}`); continue; }
    if (JSON.stringify(ours) !== JSON.stringify(theirs)) errors.push(`${s.name}: schema differs from @foxglove/schemas`);
    check(JSON.parse(new TextDecoder().decode(rec.data)), theirs, name, errors);
    checked++;
  }
}
console.log(JSON.stringify({ messages, checked, errors }));
