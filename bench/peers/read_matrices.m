## M = read_matrices (PATH): the matrices of a peer model file written by
## bench/peer_files.h (each: int64 rows, int64 cols, then the doubles column by column),
## as a cell array in file order.
function M = read_matrices (path)
  fid = fopen (path, "r", "ieee-le");
  if (fid < 0)
    error ("read_matrices: cannot open %s", path);
  endif
  M = {};
  while (true)
    shape = fread (fid, 2, "int64");
    if (numel (shape) < 2)
      break;
    endif
    values = fread (fid, shape(1) * shape(2), "double");
    if (numel (values) != shape(1) * shape(2))
      fclose (fid);
      error ("read_matrices: %s ends inside a %dx%d matrix", path, shape(1), shape(2));
    endif
    M{end + 1} = reshape (values, shape(1), shape(2));
  endwhile
  fclose (fid);
endfunction
