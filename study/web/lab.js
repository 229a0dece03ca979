/*
 * Lab mode (platform "lab"): the experimenter types the participant id (twice, to catch typos) and the study
 * starts at /study?participant=ID. A returning id resumes that participant's session. lab.html loads this
 * module with <script type="module">, which runs once the page has been parsed.
 */

const form = document.getElementById("facsim-lab-form");
const first = document.getElementById("facsim-lab-id");
const second = document.getElementById("facsim-lab-id2");
const error = document.getElementById("facsim-lab-error");

// the study's title on the prompt: a nicety, so a failure leaves the page as it is
fetch("/api/study", { cache: "no-store" })
  .then((r) => r.json())
  .then((info) => {
    if (info && info.title) {
      document.getElementById("facsim-lab-title").textContent = info.title;
      document.title = `${info.title} (lab)`;
    }
  })
  .catch(() => {});

first.focus();

function refuse(message) {
  error.textContent = message;
  error.hidden = false;
}

form.addEventListener("submit", (event) => {
  event.preventDefault();
  const id = first.value.trim();
  if (!id || !/^[A-Za-z0-9._-]+$/.test(id)) {
    refuse("Use letters, digits, dots, dashes and underscores only.");
    return;
  }
  if (id !== second.value.trim()) {
    refuse("The two ids differ: please type them again.");
    return;
  }
  window.location.assign(`/study?participant=${encodeURIComponent(id)}`);
});
