"""The report as a document: its outline of main part and appendix with contents and links
(:mod:`~reports.document.outline`) and the PDF writer (:mod:`~reports.document.writer`)."""
