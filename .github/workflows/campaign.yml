# Runs the report's catalog as a campaign on every push and pull request: the job fails
# when a design's verdict changes (exit 1) or the campaign is wrong (exit 2). The JUnit
# file feeds the test report; the database keeps every result and counterexample for
# `nlverify replay` and `nlverify results` after the run.
name: campaign

on:
  push:
  pull_request:

jobs:
  catalog:
    runs-on: ubuntu-latest
    timeout-minutes: 20
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install
        run: python -m pip install -e .
      - name: Run the catalog campaign
        # plain progress lines every few seconds in the log (stderr is not a terminal)
        run: >-
          nlverify campaign campaigns/report-catalog.yaml --workers 2
          --junit campaign-junit.xml --db campaign.db
      - name: Upload the JUnit report and the results database
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: campaign-results
          path: |
            campaign-junit.xml
            campaign.db
