// Sorts a leaderboard's table by the column whose header is clicked (numbers as numbers, a
// value's bootstrap interval "[lo, hi]" ignored, "-" and "n/a" last); a second click reverses.
document.addEventListener("DOMContentLoaded", () => {
  const value = (cell) => {
    const text = cell.textContent.trim().split(" [")[0];
    const number = Number.parseFloat(text);
    return Number.isNaN(number) ? text : number;
  };
  for (const table of document.querySelectorAll(".stella-board table")) {
    const body = table.tBodies[0];
    table.querySelectorAll("thead th").forEach((th, column) => {
      th.addEventListener("click", () => {
        const ascending = th.getAttribute("aria-sort") !== "ascending";
        table.querySelectorAll("thead th").forEach((h) => h.removeAttribute("aria-sort"));
        th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
        const rows = Array.from(body.rows);
        rows.sort((a, b) => {
          const x = value(a.cells[column]);
          const y = value(b.cells[column]);
          if (typeof x !== typeof y) return typeof x === "number" ? -1 : 1;
          const order = x < y ? -1 : x > y ? 1 : 0;
          return ascending ? order : -order;
        });
        rows.forEach((row) => body.appendChild(row));
      });
    });
  }
});
