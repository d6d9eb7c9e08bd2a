# A ground-station project's CI: its own tests against slidequad vehicles (docs/testing.md).
# Copy to .github/workflows/gcs-tests.yml in your repository; it assumes your tests are in tests/
# and use the slidequad fixtures (slidequad_vehicle, slidequad_profile_vehicle, slidequad_swarm).
name: gcs-tests

on: [push, pull_request]

jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install slidequad (its pytest plugin comes with it) and the project
        run: |
          python -m pip install "slidequad[fast]" pytest pytest-xdist mavsdk
          python -m pip install -e .
      - name: Compile the vehicle's flight kernels once, before the test workers start vehicles
        run: slidequad-sitl --lockstep --duration 1 --no-mavlink --no-log --state-dir "$RUNNER_TEMP/warm-up"
      - name: Test against the vehicle, both autopilot profiles, two workers
        run: >
          python -m pytest tests -n 2 --slidequad-speedup 4 --slidequad-profiles px4,ardupilot
          --junitxml=results/junit.xml --basetemp=results/tmp
      - name: Keep the JUnit report and the vehicles' logs (the failing tests' log dirs are in junit.xml)
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: gcs-test-results
          path: results/
          retention-days: 14
