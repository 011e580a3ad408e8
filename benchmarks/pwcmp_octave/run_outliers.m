% Validation helper: pwcmp's pw_outlier_analysis on per-object observer matrices.
% IN_DIR/<object>.txt holds one row per observer (the N x N counts flattened column-major, as
% pwcmp's MM); all objects share the observers. Writes OUT_FILE: per observer L and dist_L.
pkg load statistics
addpath(pwcmp_dir);
addpath(fileparts(mfilename('fullpath')));
warning('off', 'all');
files = dir(fullfile(in_dir, '*.txt'));
Ms = {};
for f = 1:numel(files)
  Ms{end+1} = load(fullfile(in_dir, files(f).name));
end
[L, dist_L] = pw_outlier_analysis(Ms);
fid = fopen(out_file, 'w');
fprintf(fid, '%.17g %.17g\n', [L dist_L]');
fclose(fid);
