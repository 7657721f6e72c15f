// The label pad's page: it shows what the server answers and sends the keys pressed.
// It holds no logic of its own: every key, valid or not, goes to POST /key, and the
// server's annotation decides. Text is only ever set as textContent (never parsed as HTML).
"use strict";

const byId = (id) => document.getElementById(id);

async function ask(path, body) {
  const init = body === undefined ? {} : { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
  const reply = await fetch(path, init);
  const doc = await reply.json();
  if (!reply.ok) throw new Error(doc.error);
  return doc;
}

function button(key, meaning, stopped) {
  const element = document.createElement("button");
  const label = document.createElement("kbd");
  label.textContent = key;
  element.append(label, " ", meaning);
  element.dataset.key = key;
  element.disabled = stopped;
  element.addEventListener("click", () => press(key));
  return element;
}

function render(state) {
  byId("session").textContent = state.session;
  byId("annotator").textContent = state.annotator;
  byId("keys").replaceChildren(...state.legend.map(([key, meaning]) => button(key, meaning, state.stopped)));
  byId("progress").textContent = state.progress;
  byId("recent").replaceChildren(...state.recent.map((line) => {
    const item = document.createElement("li");
    item.textContent = line;
    return item;
  }));
}

function show(line, ok) {
  const status = byId("status");
  status.textContent = line;
  status.className = ok ? "ok" : "bad";
}

async function press(key) {
  try {
    const reply = await ask("/key", { key });
    render(reply.state);
    show(reply.outcome.line, reply.outcome.ok);
  } catch (err) {
    show(`the pad did not take ${key}: ${err.message}`, false);
  }
}

document.addEventListener("keydown", (event) => {
  if (event.key.length !== 1 || event.key.trim() === "" || event.ctrlKey || event.metaKey || event.altKey) return;
  event.preventDefault();
  press(event.key);
});

ask("/state").then(render, (err) => show(`the pad does not answer: ${err.message}`, false));
