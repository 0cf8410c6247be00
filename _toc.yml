# Table of contents (Jupyter Book 1 / sphinx-external-toc format).
# Add a chapter here once its file exists; with only_build_toc_files: true nothing else is built.
format: jb-book
root: book/index
parts:
  - caption: Front matter
    chapters:
      - file: book/how_to_use
      - file: book/notation
      - file: book/teaching
  - caption: Chapters
    numbered: true
    chapters:
      - file: chapters/ch01_introduction
      - file: chapters/ch02_background
      - file: chapters/ch03_acf
      - file: chapters/ch04_nash_acf
      - file: chapters/ch05_camp
      - file: chapters/ch06_nms_acf
      - file: chapters/ch07_looking_forward
  - caption: Appendices
    chapters:
      - file: chapters/appA_nash_acf_proofs
      - file: chapters/appB_camp_proofs
      - file: chapters/appC_nms_acf_proofs
  - caption: Back matter
    chapters:
      - file: book/glossary
      - file: book/bibliography
