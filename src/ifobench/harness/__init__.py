"""The fixed protocol: suites, submissions, the budgeted training env, evaluation, the runner and results."""
