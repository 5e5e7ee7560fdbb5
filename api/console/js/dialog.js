// The confirmation dialog every vehicle command goes through (a modal <dialog>: focus stays in
// it, Escape cancels, focus returns to the button that opened it).

import { clear, h } from "./svg.js";

/**
 * Ask before doing `title`; resolves true only when the operator presses the confirm button.
 * @param {{title: string, body: (string|Node)[], confirm: string}} what
 */
export function confirmAction({ title, body, confirm }) {
  const dialog = document.getElementById("confirm");
  const opener = document.activeElement;
  document.getElementById("confirm-title").textContent = title;
  const text = clear(document.getElementById("confirm-text"));
  for (const part of body) text.append(typeof part === "string" ? h("p", { text: part }) : part);
  const ok = document.getElementById("confirm-ok");
  ok.textContent = confirm;
  dialog.returnValue = "";
  return new Promise((resolve) => {
    dialog.addEventListener(
      "close",
      () => {
        if (opener && typeof opener.focus === "function") opener.focus();
        resolve(dialog.returnValue === "ok");
      },
      { once: true },
    );
    dialog.showModal();
    document.getElementById("confirm-cancel").focus();
  });
}
