// DOM helpers shared by the panels.

export function h(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (value === undefined || value === null || value === false) continue;
    if (key === "class") node.className = value;
    else if (key === "text") node.textContent = value;
    else if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
    else if (key === "dataset") Object.assign(node.dataset, value);
    else node.setAttribute(key, value === true ? "" : String(value));
  }
  for (const child of children.flat()) {
    if (child !== null && child !== undefined) node.append(child);
  }
  return node;
}

export const $ = (selector, root = document) => root.querySelector(selector);

/** A definition list from [[term, value, cls?], ...]. */
export function facts(rows, cls = "facts") {
  return h("dl", { class: cls }, rows.filter(Boolean).flatMap(([term, value, klass]) => [
    h("dt", { text: term }), h("dd", { class: klass, text: value }),
  ]));
}

export function when(seconds) {
  if (seconds === null || seconds === undefined) return "–";
  const date = new Date(seconds);
  return date.toLocaleString(undefined, { hour12: false });
}
