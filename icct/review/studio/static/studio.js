"use strict";
// The studio page: plain JS, no build step. Every text from the policy reaches the page
// through textContent (never innerHTML); the tree picture is the server's sanitized SVG.

const token = new URLSearchParams(location.search).get("token") || "";
let policy = null;   // the working IR document (GET /api/policy)
let view = null;     // the analysis and changes (POST /api/policy, GET /api/state)
let selected = null; // the node id being edited

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) {
    if (c === null || c === undefined) continue;
    e.append(c instanceof Node ? c : String(c));
  }
  return e;
}

async function api(method, path, body) {
  const init = {method, headers: {"Authorization": "Bearer " + token}};
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const response = await fetch(path, init);
  let data = null;
  try { data = await response.json(); } catch (e) { data = null; }
  if (!response.ok) {
    throw new Error((data && data.error) || (response.status + " " + response.statusText));
  }
  return data;
}

function banner(text, ok) {
  const b = document.getElementById("banner");
  b.hidden = !text;
  b.textContent = text || "";
  b.className = ok ? "ok" : "";
}

function num(x) {
  if (x === null || x === undefined) return "–";
  return String(x);
}

function named(values) {
  if (!values) return "–";
  return Object.entries(values).map(([k, v]) => k + " = " + num(v)).join(", ");
}

function badge(status, vacuous) {
  return el("span", {class: "badge " + status + (vacuous ? " vacuous" : "")},
            vacuous ? status + " (vacuous)" : status);
}

// ------------------------------------------------------------------------ rendering

function renderPicture() {
  const box = document.getElementById("picture");
  box.replaceChildren();
  if (!view.picture) {
    box.append(el("p", {}, "No picture: " + (view.picture_note || "unavailable")));
    box.append(outline());
    return;
  }
  const parsed = new DOMParser().parseFromString(view.picture, "text/html");
  const svg = document.importNode(parsed.body.querySelector("svg"), true);
  box.append(svg);
  const touched = new Set(view.changes.tree.leaves_touched);
  for (const g of svg.querySelectorAll("g.node[data-node]")) {
    const id = Number(g.getAttribute("data-node"));
    if (touched.has(id)) g.classList.add("touched");
    if (id === selected) g.classList.add("selected");
    g.addEventListener("click", () => select(id));
  }
}

function outline() {
  // Without Graphviz: the tree as a clickable indented list.
  const list = el("ul", {});
  const walk = (i, depth, label) => {
    const n = policy.nodes[i];
    const text = n.split ? policy.inputs[n.split.feature].name + " " + n.split.op + " " +
      n.split.threshold : "leaf " + i;
    list.append(el("li", {"data-node": String(i), onclick: () => select(i)},
                   "\u00a0".repeat(depth * 4) + label + text));
    if (n.split) { walk(n.true, depth + 1, "yes: "); walk(n.false, depth + 1, "no: "); }
  };
  walk(0, 0, "");
  return list;
}

function renderProperties() {
  const body = document.querySelector("#properties tbody");
  body.replaceChildren();
  if (!view.properties.length) {
    body.append(el("tr", {}, el("td", {colspan: "4"},
      "No property file: start the studio with --properties FILE to re-verify properties.")));
  }
  const changed = new Set(view.changes.verdicts.map((v) => v.name));
  for (const p of view.properties) {
    const was = view.original.properties[p.name];
    const verdict = el("td", {class: "verdict"}, badge(p.status, p.vacuous));
    if (was !== undefined && was !== p.status) {
      verdict.append(el("span", {class: "was"}, "was " + was));
    }
    let cex = named(p.counterexample);
    if (p.counterexample && p.action) cex += "; action = " + p.action;
    else if (p.counterexample && p.outputs) cex += "; " + named(p.outputs);
    const row = el("tr", {class: changed.has(p.name) ? "property changed" : "property",
                          "data-name": p.name},
                   el("td", {}, p.name), verdict, el("td", {}, p.method),
                   el("td", {class: "num"}, cex));
    if (p.reason) row.children[1].append(el("span", {class: "was"}, p.reason));
    body.append(row);
  }
  document.getElementById("verify-time").textContent =
    "re-verified in " + (view.seconds.total * 1000).toFixed(0) + " ms";
}

function renderBounds() {
  const head = document.querySelector("#bounds thead");
  const body = document.querySelector("#bounds tbody");
  body.replaceChildren();
  const discrete = policy.actions !== null;
  head.replaceChildren(discrete
    ? el("tr", {}, el("th", {}, "action"), el("th", {}, "taken"), el("th", {}, "originally"))
    : el("tr", {}, el("th", {}, "output"), el("th", {}, "min"), el("th", {}, "max"),
         el("th", {}, "originally")));
  for (const [name, b] of Object.entries(view.bounds)) {
    const o = view.original.bounds[name];
    if (discrete) {
      const same = o && o.reachable === b.reachable;
      body.append(el("tr", {class: same ? "" : "changed"}, el("td", {}, name),
        el("td", {}, b.reachable ? "yes" : "never"),
        el("td", {}, o ? (o.reachable ? "yes" : "never") : "–")));
    } else {
      const same = o && o.min === b.min && o.max === b.max;
      body.append(el("tr", {class: same ? "" : "changed"}, el("td", {}, name),
        el("td", {class: "num"}, num(b.min)), el("td", {class: "num"}, num(b.max)),
        el("td", {class: "num"}, o ? num(o.min) + " .. " + num(o.max) : "–")));
    }
  }
}

function renderChanges() {
  const box = document.getElementById("changes");
  box.replaceChildren();
  const edits = document.getElementById("edits");
  edits.replaceChildren(...view.edits.map((e) => el("li", {}, "edit " + e.edit + ": " + e.text)));
  const c = view.changes;
  const items = [];
  for (const v of c.verdicts) items.push(v.name + ": " + (v.before || "new") + " → " + v.after);
  for (const b of c.bounds) items.push(b.name + " " + b.what + ": " + num(b.before) + " → " +
                                       num(b.after));
  for (const t of c.tree.changes) items.push(t.text);
  if (c.tree.leaves_touched.length) {
    items.push("leaves touched: " + c.tree.leaves_touched.join(", ") + " (outlined orange)");
  }
  if (!items.length) { box.append(el("p", {}, "None: this is the original policy.")); return; }
  box.append(el("ul", {}, ...items.map((t) => el("li", {}, t))));
}

function renderPlotControls() {
  const fill = (id, names, value) => {
    const s = document.getElementById(id);
    const keep = s.value;
    s.replaceChildren(...names.map((n) => el("option", {value: n}, n)));
    s.value = names.includes(keep) ? keep : value;
  };
  const inputs = view.inputs;
  if (inputs.length < 2) {
    document.querySelector(".plot-controls").hidden = true;
    document.getElementById("plot").hidden = true;
    return;
  }
  fill("plot-x", inputs, view.plot_axes[0]);
  fill("plot-y", inputs, view.plot_axes[1]);
  fill("plot-output", view.outputs, view.outputs[0]);
  document.getElementById("plot-output-label").hidden = !view.outputs.length;
}

function redrawPlot() {
  const img = document.getElementById("plot");
  if (img.hidden) return;
  const q = new URLSearchParams({token, sha: view.sha256});
  q.set("x", document.getElementById("plot-x").value);
  q.set("y", document.getElementById("plot-y").value);
  if (view.outputs.length) q.set("output", document.getElementById("plot-output").value);
  const sha = view.sha256;
  img.onload = () => { img.dataset.loaded = sha; };
  img.src = "/api/plot?" + q.toString();
}

function render(first) {
  document.getElementById("policy-name").textContent = policy.name;
  document.getElementById("sha").textContent = view.sha256.slice(0, 16) + "…";
  document.getElementById("sha").title = view.sha256;
  document.getElementById("undo").disabled = !view.can_undo;
  document.getElementById("redo").disabled = !view.can_redo;
  document.getElementById("report").href = "/api/report?token=" + encodeURIComponent(token);
  document.getElementById("rollout").hidden = !view.env;
  if (first) renderPlotControls();
  renderPicture();
  renderProperties();
  renderBounds();
  renderChanges();
  if (selected !== null && selected < policy.nodes.length) showEditor(selected);
  else { selected = null; document.getElementById("editor").hidden = true; }
  redrawPlot();
}

// ------------------------------------------------------------------------ editing

function select(id) {
  selected = id;
  for (const g of document.querySelectorAll("#picture g.node")) {
    g.classList.toggle("selected", Number(g.getAttribute("data-node")) === id);
  }
  showEditor(id);
}

function parseNumber(text, what) {
  const t = text.trim();
  const x = Number(t);
  if (t === "" || !Number.isFinite(x)) throw new Error(what + ": " + JSON.stringify(text) +
                                                       " is not a finite number");
  return x;
}

function numberInput(id, value) {
  return el("input", {type: "text", id, value: String(value), spellcheck: "false"});
}

function leavesUnder(i) {
  const out = [];
  const stack = [i];
  while (stack.length) {
    const k = stack.pop();
    const n = policy.nodes[k];
    if (n.split) stack.push(n.false, n.true); else out.push(k);
  }
  return out.sort((a, b) => a - b);
}

function showEditor(id) {
  const box = document.getElementById("editor");
  box.hidden = false;
  const node = policy.nodes[id];
  const message = el("div", {class: "error", id: "editor-error"});
  const apply = (make) => async () => {
    message.textContent = "";
    let next;
    try { next = make(); } catch (e) { message.textContent = e.message; return; }
    await submit(next, message);
  };
  if (node.split) {
    const s = node.split;
    const input = policy.inputs[s.feature];
    const op = el("select", {id: "operator"}, el("option", {value: "<="}, "≤"),
                  el("option", {value: "<"}, "<"));
    op.value = s.op;
    const threshold = numberInput("threshold", s.threshold);
    const doApply = apply(() => {
      const next = structuredClone(policy);
      next.nodes[id].split.threshold = parseNumber(threshold.value, "threshold");
      next.nodes[id].split.op = op.value;
      return next;
    });
    threshold.addEventListener("keydown", (e) => { if (e.key === "Enter") doApply(); });
    const leaves = leavesUnder(id);
    const choice = el("select", {id: "replace-with"},
                      ...leaves.map((k) => el("option", {value: String(k)}, "a copy of leaf " + k)));
    box.replaceChildren(
      el("h3", {}, "Split (node " + id + "): go to ‘yes’ when"),
      el("div", {class: "row"}, el("b", {}, input.name), op, threshold,
         input.unit ? el("span", {}, input.unit) : null,
         el("button", {id: "apply", onclick: doApply}, "Apply")),
      el("div", {class: "row"}, "Replace this subtree by", choice,
         el("button", {id: "replace", onclick: apply(() =>
           replaceSubtree(policy, id, Number(choice.value)))}, "Replace")),
      message);
    threshold.focus();
    return;
  }
  const leaf = node.leaf;
  const rows = [el("h3", {}, "Leaf " + id + " (" + leaf.kind + ")")];
  const read = [];
  if (leaf.kind === "linear") {
    leaf.outputs.forEach((o, j) => {
      const out = policy.outputs[j];
      const bias = numberInput("bias-" + j, o.bias);
      read.push((next) => { next.nodes[id].leaf.outputs[j].bias = parseNumber(bias.value, "bias"); });
      const row = el("div", {class: "row"}, el("b", {}, out.name + " ="), "bias", bias);
      o.terms.forEach((t, k) => {
        const coef = numberInput("coef-" + j + "-" + k, t.coef);
        read.push((next) => {
          next.nodes[id].leaf.outputs[j].terms[k].coef = parseNumber(coef.value, "coefficient");
        });
        row.append(" +", coef, "·" + policy.inputs[t.feature].name,
          el("button", {title: "remove this term", onclick: apply(() => {
            const next = structuredClone(policy);
            next.nodes[id].leaf.outputs[j].terms.splice(k, 1);
            return next;
          })}, "×"));
      });
      const unused = policy.inputs.map((inp, f) => f)
        .filter((f) => !o.terms.some((t) => t.feature === f));
      if (unused.length) {
        const pick = el("select", {}, ...unused.map((f) =>
          el("option", {value: String(f)}, policy.inputs[f].name)));
        row.append(pick, el("button", {onclick: apply(() => {
          const next = structuredClone(policy);
          next.nodes[id].leaf.outputs[j].terms.push({feature: Number(pick.value), coef: 0});
          return next;
        })}, "add term"));
      }
      rows.push(row);
    });
  } else {
    const key = leaf.kind === "constant" ? "values" : "probs";
    const names = leaf.kind === "constant" ? policy.outputs.map((o) => o.name) : policy.actions;
    const row = el("div", {class: "row"});
    leaf[key].forEach((v, k) => {
      const input = numberInput(key + "-" + k, v);
      read.push((next) => { next.nodes[id].leaf[key][k] = parseNumber(input.value, names[k]); });
      row.append(el("b", {}, names[k]), input);
    });
    rows.push(row);
  }
  const doApply = apply(() => {
    const next = structuredClone(policy);
    for (const r of read) r(next);
    return next;
  });
  rows.push(el("div", {class: "row"}, el("button", {id: "apply", onclick: doApply}, "Apply")),
            message);
  box.replaceChildren(...rows);
  for (const i of box.querySelectorAll("input")) {
    i.addEventListener("keydown", (e) => { if (e.key === "Enter") doApply(); });
  }
}

function replaceSubtree(doc, root, keep) {
  // The subtree at `root` becomes a copy of leaf `keep`; the other nodes keep their order.
  const drop = new Set();
  const stack = [];
  const r = doc.nodes[root];
  if (r.split) stack.push(r.true, r.false);
  while (stack.length) {
    const k = stack.pop();
    drop.add(k);
    const n = doc.nodes[k];
    if (n.split) stack.push(n.true, n.false);
  }
  const index = [];
  let next = 0;
  doc.nodes.forEach((n, i) => { index[i] = drop.has(i) ? -1 : next++; });
  const nodes = [];
  doc.nodes.forEach((n, i) => {
    if (drop.has(i)) return;
    if (i === root) nodes.push({leaf: structuredClone(doc.nodes[keep].leaf)});
    else if (n.split) nodes.push({split: n.split, true: index[n.true], false: index[n.false]});
    else nodes.push(n);
  });
  const out = structuredClone(doc);
  out.nodes = structuredClone(nodes);
  selected = index[root];
  return out;
}

async function submit(next, message) {
  try {
    view = await api("POST", "/api/policy", next);
    policy = await api("GET", "/api/policy");
    banner("");
    render(false);
  } catch (e) {
    if (message) message.textContent = e.message;
    banner("Refused: " + e.message + " (the working policy is unchanged)");
  }
}

async function step(path) {
  try {
    view = await api("POST", path);
    policy = await api("GET", "/api/policy");
    banner("");
    render(false);
  } catch (e) { banner(e.message); }
}

async function save() {
  try {
    const r = await api("POST", "/api/save");
    banner("Saved " + r.path + " (sha256 " + r.sha256.slice(0, 16) + "…, " + r.edits +
           " changes, edited from " + r.edited_from.slice(0, 16) + "…)", true);
  } catch (e) { banner("Save failed: " + e.message); }
}

async function runRollout() {
  const box = document.getElementById("rollout-result");
  box.replaceChildren(el("p", {}, "running…"));
  try {
    const r = await api("POST", "/api/rollout", {episodes: 5});
    const returns = r.returns.map((x) => x.toFixed(2)).join(", ");
    box.replaceChildren(
      el("p", {}, "returns " + returns + " (mean " + r.mean_return.toFixed(2) + "); " +
         (100 * r.share_inside_domain).toFixed(1) + "% of " + r.steps +
         " visited states inside the declared domain; " + r.leaves_visited + " of " +
         r.leaves + " leaves used"),
      el("img", {src: r.plot, alt: "rollout trace"}));
  } catch (e) { box.replaceChildren(el("p", {class: "error"}, e.message)); }
}

async function start() {
  try {
    policy = await api("GET", "/api/policy");
    view = await api("GET", "/api/state");
  } catch (e) { banner("Cannot load the policy: " + e.message); return; }
  render(true);
  document.getElementById("undo").addEventListener("click", () => step("/api/undo"));
  document.getElementById("redo").addEventListener("click", () => step("/api/redo"));
  document.getElementById("save").addEventListener("click", save);
  document.getElementById("run-rollout").addEventListener("click", runRollout);
  for (const id of ["plot-x", "plot-y", "plot-output"]) {
    document.getElementById(id).addEventListener("change", () => redrawPlot());
  }
  document.addEventListener("keydown", (e) => {
    if (!(e.ctrlKey || e.metaKey) || e.target.tagName === "INPUT") return;
    if (e.key === "z" && view.can_undo) { e.preventDefault(); step("/api/undo"); }
    if (e.key === "y" && view.can_redo) { e.preventDefault(); step("/api/redo"); }
  });
}

start();
