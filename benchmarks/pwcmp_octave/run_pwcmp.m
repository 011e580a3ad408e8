% Validation helper: run pwcmp's pw_scale.m (unchanged) on every matrix in IN_DIR/*.txt
% (whitespace-separated N x N counts, D(i,j) = times i chosen over j) for both priors and both
% regularizations; writes OUT_DIR/<name>__<prior>__<regularization>.txt (one JOD per line).
% Usage: octave --no-gui --eval "pwcmp_dir='...'; in_dir='...'; out_dir='...'; run_pwcmp"
pkg load statistics
addpath(pwcmp_dir);
addpath(fileparts(mfilename('fullpath')));   % the optimoptions shim
warning('off', 'all');
files = dir(fullfile(in_dir, '*.txt'));
priors = {'gaussian', 'none'};
regs = {'mean0', 'fix0'};
for f = 1:numel(files)
  D = load(fullfile(in_dir, files(f).name));
  [~, name] = fileparts(files(f).name);
  for p = 1:2
    for r = 1:2
      Q = pw_scale(D, {'prior', priors{p}, 'regularization', regs{r}});
      fid = fopen(fullfile(out_dir, sprintf('%s__%s__%s.txt', name, priors{p}, regs{r})), 'w');
      fprintf(fid, '%.17g\n', Q);
      fclose(fid);
    end
  end
end
