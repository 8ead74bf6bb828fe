# A dct-bench campaign on a GitHub Actions matrix: one job per shard, then a merge job.
# Copy to .github/workflows/campaign.yml of the repository that runs the campaign.
name: campaign
on:
  workflow_dispatch:
    inputs:
      campaign:
        description: campaign file
        default: bench-configs/campaigns/paper_crossing_preselect.toml
env:
  CAMPAIGN: ${{ inputs.campaign || 'bench-configs/campaigns/paper_crossing_preselect.toml' }}
  SHARDS: 4
jobs:
  shard:
    runs-on: ubuntu-latest
    strategy:
      fail-fast: false
      matrix:
        shard: [0, 1, 2, 3]
    env:
      DCT_SHARD_INDEX: ${{ matrix.shard }}
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@stable
      - run: cargo build --release --locked --bin dct-bench
      - name: run shard
        run: DCT_BENCH=target/release/dct-bench OUT=runs sh deploy/shard-entrypoint.sh
      - uses: actions/upload-artifact@v4
        with:
          name: shard-${{ matrix.shard }}
          path: runs/shard-${{ matrix.shard }}
  merge:
    needs: shard
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: dtolnay/rust-toolchain@stable
      - run: cargo build --release --locked --bin dct-bench
      - uses: actions/download-artifact@v4
        with:
          path: shards
          pattern: shard-*
      - name: merge
        run: target/release/dct-bench merge runs/merged shards/shard-*
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: campaign-results
          path: |
            runs/merged/results.csv
            runs/merged/results.jsonl
            runs/merged/report.md
            runs/merged/*.png
            runs/merged/campaign.json
