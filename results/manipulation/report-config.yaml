which: manipulation
root: results/manipulation
figure_runs: '*-seed1-*'
