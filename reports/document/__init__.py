"""The report as a document: its printable pages (portrait A4, tables split over pages, text
pages, page numbers: :mod:`~reports.document.layout`), its outline of main part and appendix
with contents and links (:mod:`~reports.document.outline`) and the PDF writer
(:mod:`~reports.document.writer`)."""
