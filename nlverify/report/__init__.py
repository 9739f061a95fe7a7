"""Self-contained HTML reports of stored runs: pages, templates and inline SVG plots."""
