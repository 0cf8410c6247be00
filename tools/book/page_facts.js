// Loaded into each page by tools/book/check_server.py (only while check_browser.sh looks at the
// book). Once MathJax has typeset the page, it measures what a reader would trip on and writes
// the measurements as JSON into <script type="application/json" id="actbook-page-facts">, which
// `chromium --dump-dom` saves; tools/book/page_rules.py turns them into pass or fail.
(function () {
  "use strict";
  const SOLUTION = /^\s*#\s*Solution/i;

  function visible(el) {
    return el.checkVisibility ? el.checkVisibility() : el.getClientRects().length > 0;
  }

  function snippet(el) {
    return (el.getAttribute("alt") || el.textContent || el.getAttribute("src") || el.tagName)
      .replace(/\s+/g, " ").trim().slice(0, 80);
  }

  // Whether el, or an ancestor inside the column that itself fits the column, scrolls sideways.
  function scrolls(el, column, right) {
    for (let node = el; node && node !== column.parentElement; node = node.parentElement) {
      const overflow = getComputedStyle(node).overflowX;
      if ((overflow === "auto" || overflow === "scroll") && node.getBoundingClientRect().right <= right + 1) {
        return true;
      }
    }
    return false;
  }

  function wide(column) {
    const box = column.getBoundingClientRect();
    const right = box.right - parseFloat(getComputedStyle(column).paddingRight);
    const found = [];
    column.querySelectorAll('table, mjx-container[display="true"], pre, img, iframe').forEach(function (el) {
      if (!visible(el)) { return; }
      const rect = el.getBoundingClientRect();
      const extent = Math.max(rect.right, rect.left + el.scrollWidth);
      if (extent > right + 1) {
        found.push({kind: el.tagName.toLowerCase(), overflow_px: Math.round(extent - right),
                    scrolls: scrolls(el, column, right), text: snippet(el)});
      }
    });
    return found;
  }

  function solutions(column) {
    return Array.from(column.querySelectorAll("pre"))
      .filter(function (pre) { return visible(pre) && SOLUTION.test(pre.textContent); })
      .map(snippet);
  }

  // Images that failed to load, or whose pixels are all one colour (a figure with nothing drawn).
  function images(column) {
    return Array.from(column.querySelectorAll("img")).map(function (img) {
      const fact = {text: snippet(img), width: img.naturalWidth, height: img.naturalHeight, colours: 0};
      if (img.complete && img.naturalWidth > 0) {
        const canvas = document.createElement("canvas");
        canvas.width = Math.min(img.naturalWidth, 400);
        canvas.height = Math.min(img.naturalHeight, 400);
        const context = canvas.getContext("2d");
        context.drawImage(img, 0, 0, canvas.width, canvas.height);
        try {
          const pixels = context.getImageData(0, 0, canvas.width, canvas.height).data;
          const seen = new Set();
          for (let k = 0; k < pixels.length && seen.size < 2; k += 4) {
            seen.add(pixels[k] + "," + pixels[k + 1] + "," + pixels[k + 2] + "," + pixels[k + 3]);
          }
          fact.colours = seen.size;
        } catch (error) {  // a cross-origin image taints the canvas: its pixels cannot be read
          fact.colours = -1;
        }
      }
      return fact;
    });
  }

  function report() {
    const column = document.querySelector("article.bd-article") || document.querySelector("main") || document.body;
    const facts = {column_px: Math.round(column.getBoundingClientRect().width), wide: wide(column),
                   solutions: solutions(column), images: images(column)};
    const out = document.createElement("script");
    out.type = "application/json";
    out.id = "actbook-page-facts";
    out.textContent = JSON.stringify(facts).replace(/</g, "\\u003c");
    document.body.appendChild(out);
  }

  window.addEventListener("load", function () {
    const typeset = window.MathJax && MathJax.startup && MathJax.startup.promise;
    Promise.resolve(typeset).then(function () { setTimeout(report, 1000); });
  });
})();
