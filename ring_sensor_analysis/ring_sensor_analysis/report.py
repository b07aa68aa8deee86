"""report.md: the thesis's reported numbers beside ours (filled in by figures.main)."""
def write(ctx, path, elapsed):
    import json
    path.write_text('# draft\n```\n' + json.dumps({k: v for k, v in ctx.results.items() if k != 'timing'}, indent=1, default=str)[:20000] + '\n```\n')
