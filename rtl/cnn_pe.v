// cnn_pe -- one processing element: owns grid columns [c0, c0 + SW) and sweeps them row by row.
// The stripe's first column c0 is an input tied to a constant at the instance, so PEs of equal
// stripe width are one module (a synthesizer maps it once).
//
// docs/microarch.md is the contract. Per step the PE issues, for every non-fixed cell of its
// stripe (row by row, columns ascending) and every layer p, the layer's tap list (self, input,
// then (q, s) ascending; lane g's share in `tp_l<gg>.hex`) G taps per cycle: G = K with space-invariant coefficients
// (registers), G = min(K, W) when they stream from template memory (W words per cycle), i.e.
// c_p = ceil(T_p / G) issue cycles per (cell, layer). Fixed cells are not in the live list and
// cost no cycle. Pipeline (D stages), stage names as prefixes:
//   1 issue  -- tap descriptors are decoded and the addresses of the template words and state
//               operands go to the memories (synchronous read ports: the words arrive in stage 2)
//   2 s2_    -- operand select, K multipliers; each product is aligned (sh_u or sh_w) in 64 bits
//   3..2+A   lv_  -- adder tree, A = ceil(log2 K) levels
//   3+A      accumulate (64-bit guard accumulator, + bias on the first group) -> ra_
//   4+A      round / saturate (cnn_update) -> z_[0]
//   5+A..D   z_[1..NPAD] delay, z_[NPAD] is the write-back stage
// The state lives in two banks (read `bank`, write ~bank); neighbour columns of the adjacent PEs
// arrive in the halo buffers during HALO. After its last write-back the PE raises comp_done.
//
// Memories (docs/rtl.md, "Memories"): every large memory has one write port and synchronous read
// ports, so a synthesizer maps it to block RAM. The u memory (both banks) is replicated once per
// read port: one copy per lane (R = max(G, HW) copies; the first HW also feed the halo sender
// when the lanes are idle) plus the "own" copy (the cell's own u, and the debug port when idle);
// the w memory has the own port only. Every copy takes the same writes (host load, write-back).
// The cell's own u and w ride down the pipeline to the round stage instead of being read again.
`default_nettype none

module cnn_pe (
    clk,
    c0,
    rst,
    init_done,
    bank,
    step_no,
    enter_comp,
    in_comp,
    comp_done,
    in_halo,
    halo_base,
    tx_data,
    rx_left,
    rx_right,
    tm_addr,
    tm_data,
    bias_cell,
    bias_p,
    bias_data,
    fix_cell,
    fix_data,
    nb_cell,
    nb_slot,
    nb_present,
    frc_cell,
    frc_p,
    frc_data,
    ld_en,
    ld_b,
    ld_r,
    ld_cl,
    ld_p,
    ld_u,
    ld_w,
    dbg_r,
    dbg_cl,
    dbg_p,
    dbg_u,
    dbg_w,
    ev_count
);
    parameter integer ROWS = 4;
    parameter integer COLS = 5;
    parameter integer L = 2;
    parameter integer K = 3;
    parameter integer G = 3;  // taps issued per cycle (K, or min(K, W) space-variant)
    parameter integer D = 7;  // pipeline depth
    parameter integer SW = 3;  // stripe width (columns)
    parameter integer PES = 2;
    parameter integer SB = 18;
    parameter integer SF = 14;
    parameter integer VB = 18;
    parameter integer VF = 22;
    parameter integer CB = 18;
    parameter integer CF = 16;
    parameter integer TK = 0;   // extra fractional bits of the tap and input words (block scaling)
    parameter integer EF = 0;   // error-feedback rounding (noise_shaping: error_feedback)
    parameter integer DITHER = 0;   // seeded dithered rounding (noise_shaping: dither)
    parameter integer SEED = 0;
    parameter integer AB = 48;
    parameter integer KIND = 0;
    parameter integer RMODE = 6;
    parameter integer OMODE = 0;
    parameter integer AMODE = 0;
    parameter integer BND_R = 0;  // row boundary: 0 open (absent), 1 wrap, 2 replicate
    parameter integer BND_C = 0;  // column boundary
    parameter integer SV = 1;  // space-variant: coefficients stream from template memory
    parameter integer HAS_FIXED = 1;
    parameter integer HAS_NBR = 0;
    parameter integer HAS_BIAS = 0;
    parameter integer HAS_INPUT = 1;
    parameter integer TMAX = 14;  // taps per layer, padded
    parameter integer HW = 1;  // halo words per cycle
    parameter integer TAW = 8;  // lane template-ROM address bits (cnn_tmem)
    parameter NTAPS_FILE = "ntaps.hex";

    `include "cnn_fixed.vh"

    localparam integer N = ROWS * COLS;
    localparam integer CCW = cnn_abits(COLS);
    localparam integer CWB = cnn_abits(N);
    localparam integer LWB = cnn_abits(L);
    localparam integer RWB = cnn_abits(ROWS);
    localparam integer CLWB = cnn_abits(SW);
    localparam integer NLIVE = ROWS * SW;
    localparam integer LVW = cnn_abits(NLIVE + 1);
    localparam integer A = cnn_clog2(K);
    localparam integer NPAD = D - 5 - A;
    localparam integer AF = cnn_max(CF + TK + SF, CF + VF);
    localparam integer SH_U = AF - CF - TK - SF;
    localparam integer SH_W = AF - CF - VF;
    localparam integer SECOND = (KIND < 2) ? 1 : 0;
    localparam integer HALO = L * ROWS;        // words per boundary column
    localparam integer MEM = 2 * L * ROWS * SW;
    localparam integer ENTW = RWB + CLWB;
    localparam integer OPW = cnn_max(SB, VB);   // multiplier operand bits
    localparam integer LIW = cnn_abits(NLIVE);
    localparam integer CTW = 4 + LWB + RWB + CLWB;
    // error-feedback remainders: velocity cast (accumulator LSBs, D_ACC + 1 bits signed) and
    // w -> u cast (velocity LSBs, D_W + 1 bits); one word per cell and layer (no bank: each is read
    // by its own cell's round stage and written back by the same update)
    localparam integer D_ACC = AF - ((SECOND != 0) ? VF : SF);
    localparam integer D_W = VF - SF;
    localparam integer EWB = (EF != 0) ? cnn_max(D_ACC, 1) + 1 : 1;
    localparam integer EUB = (EF != 0) ? cnn_max(D_W, 1) + 1 : 1;
    localparam integer EMEM = (EF != 0) ? L * ROWS * SW : 1;
    localparam integer ZW = CTW + SB + VB + 2 + EWB + EUB;
    localparam integer NG = (TMAX + G - 1) / G;  // issue groups per layer, at most
    localparam integer TCL = (SV != 0 || HAS_INPUT != 0) ? 1 : 0;  // lane ROMs hold every cell
    localparam integer NRU = cnn_max(G, HW);    // u copies read by the lanes and the halo sender
    localparam integer MAW = cnn_abits(MEM);
    localparam integer NGW = cnn_abits(NG);
    localparam integer HXW = cnn_abits(HALO);
    localparam integer HBW = cnn_abits(2 * HALO + 2 * HW);
    // accumulator and adder-tree width: T_p <= TMAX exact CB x OPW-bit products shifted by at most
    // max(SH_U, SH_W), plus the bias word, cannot overflow it (the cast stage sees the exact sum)
    localparam integer SHM = cnn_max(SH_U, SH_W);
    localparam integer AW0 = cnn_max(CB + OPW - 2 + SHM, (HAS_BIAS != 0) ? AB - 1 + SH_U : 0) + cnn_clog2(TMAX) + 3;
    localparam integer AW = (AW0 < 64) ? AW0 : 64;

    input wire clk;
    input wire [CCW-1:0] c0;                    // first column of the stripe (a constant)
    wire [31:0] C0 = {{(32-CCW){1'b0}}, c0};
    input wire rst;
    output wire init_done;
    input wire bank;
    input wire [31:0] step_no;                  // the step being computed (the dither's step index)
    input wire enter_comp;
    input wire in_comp;
    output wire comp_done;
    input wire in_halo;
    input wire [31:0] halo_base;
    output wire [HW*SB-1:0] tx_data;
    input wire [HW*SB-1:0] rx_left;
    input wire [HW*SB-1:0] rx_right;
    output wire [TAW-1:0] tm_addr;          // lane ROM word (local cell * L + layer) * NG + group
    input wire [G*CB-1:0] tm_data;          // the G lanes' words of the last cycle's tm_addr
    output wire [CWB-1:0] bias_cell;
    output wire [LWB-1:0] bias_p;
    input wire [AB-1:0] bias_data;
    output wire [CWB-1:0] fix_cell;
    input wire fix_data;                    // of the last cycle's fix_cell
    output wire [G*CWB-1:0] nb_cell;
    output wire [G*4-1:0] nb_slot;
    input wire [G-1:0] nb_present;          // of the last cycle's nb_cell / nb_slot
    output wire [CWB-1:0] frc_cell;
    output wire [LWB-1:0] frc_p;
    input wire [SB-1:0] frc_data;           // of the last cycle's frc_cell / frc_p
    input wire ld_en;
    input wire ld_b;                        // the bank ld_u / ld_w go to
    input wire [RWB-1:0] ld_r;
    input wire [CLWB-1:0] ld_cl;
    input wire [LWB-1:0] ld_p;
    input wire [SB-1:0] ld_u;
    input wire [VB-1:0] ld_w;
    input wire [RWB-1:0] dbg_r;
    input wire [CLWB-1:0] dbg_cl;
    input wire [LWB-1:0] dbg_p;
    output wire [SB-1:0] dbg_u;             // of the last cycle's dbg_* (read when idle)
    output wire [VB-1:0] dbg_w;
    output wire [31:0] ev_count;

        // ------------------------------------------------------------------ program ROMs, registers
    reg [15:0] ntaps [0:L-1];                   // T_p
    initial $readmemh(NTAPS_FILE, ntaps);

    reg signed [SB-1:0] hl [0:HALO-1];          // left neighbour's right column [layer][row]
    reg signed [SB-1:0] hr [0:HALO-1];          // right neighbour's left column
    reg [ENTW-1:0] live [0:NLIVE-1];            // {row, local column} of each non-fixed cell
    reg [LVW-1:0] nlive;

    function integer maddr;                     // local state address
        input integer b;
        input integer p;
        input integer r;
        input integer cl;
        begin
            maddr = cnn_cmul(cnn_cmul(cnn_cmul(b, L) + p, ROWS) + r, SW) + cl;
        end
    endfunction

    function signed [63:0] sx_s;                // sign-extend a state word
        input [SB-1:0] v;
        begin
            sx_s = {{(64-SB){v[SB-1]}}, v};
        end
    endfunction

    function signed [63:0] sx_v;                // sign-extend a velocity word
        input [VB-1:0] v;
        begin
            sx_v = {{(64-VB){v[VB-1]}}, v};
        end
    endfunction

    function integer cellno;                    // global cell number of (row, local column)
        input integer r;
        input integer cl;
        input integer c;                        // the stripe's first column
        begin
            cellno = cnn_cmul(r, COLS) + c + cl;
        end
    endfunction

    // ------------------------------------------------------------------ initialisation
    // after reset: build the live list from the fixed mask (one stripe cell per cycle; the mask
    // word arrives a cycle after its address) and, for space-invariant programs, load the
    // coefficient registers from the lane ROMs' first cell (G taps per cycle)
    reg [RWB-1:0] ini_r, ini_r_d;
    reg [CLWB-1:0] ini_cl, ini_cl_d;
    reg ini_run, ini_v_d, ini_last_d;
    reg [LWB-1:0] ini_p, ini_p_d;               // layer and group of the register load
    reg [NGW-1:0] ini_j, ini_j_d;
    reg ini_tv, ini_tv_d;
    reg ini_live_done, ini_tap_done;
    assign init_done = ini_live_done & ini_tap_done;
    wire [31:0] ini_r32 = {{(32-RWB){1'b0}}, ini_r};
    wire [31:0] ini_cl32 = {{(32-CLWB){1'b0}}, ini_cl};
    wire [31:0] fix_cell32 = cellno(ini_r32, ini_cl32, C0);
    assign fix_cell = fix_cell32[CWB-1:0];
    wire is_fixed = (HAS_FIXED != 0) && fix_data;
    wire ini_last = (ini_cl32 == SW - 1) && (ini_r32 == ROWS - 1);

    always @(posedge clk) begin
        if (rst) begin
            ini_r <= {RWB{1'b0}};
            ini_cl <= {CLWB{1'b0}};
            ini_run <= 1'b1;
            ini_v_d <= 1'b0;
            ini_last_d <= 1'b0;
            nlive <= {LVW{1'b0}};
            ini_live_done <= 1'b0;
        end else begin
            ini_v_d <= ini_run;
            ini_last_d <= ini_run && ini_last;
            ini_r_d <= ini_r;
            ini_cl_d <= ini_cl;
            if (ini_run) begin
                if (ini_cl32 == SW - 1) begin
                    ini_cl <= {CLWB{1'b0}};
                    ini_r <= ini_r + 1'b1;
                end else begin
                    ini_cl <= ini_cl + 1'b1;
                end
                if (ini_last)
                    ini_run <= 1'b0;
            end
            if (ini_v_d) begin
                if (!is_fixed) begin
                    live[nlive[LIW-1:0]] <= {ini_r_d, ini_cl_d};
                    nlive <= nlive + 1'b1;
                end
                if (ini_last_d)
                    ini_live_done <= 1'b1;
            end
        end
    end

    always @(posedge clk) begin
        if (rst) begin
            ini_p <= {LWB{1'b0}};
            ini_j <= {NGW{1'b0}};
            ini_tv <= 1'b1;
            ini_tv_d <= 1'b0;
            ini_tap_done <= (SV != 0);          // streamed coefficients need no registers
        end else if (!ini_tap_done) begin
            ini_tv_d <= ini_tv;
            ini_p_d <= ini_p;
            ini_j_d <= ini_j;
            if (ini_tv) begin
                if ({{(32-NGW){1'b0}}, ini_j} == NG - 1) begin
                    ini_j <= {NGW{1'b0}};
                    ini_p <= ini_p + 1'b1;
                    if ({{(32-LWB){1'b0}}, ini_p} == L - 1)
                        ini_tv <= 1'b0;
                end else begin
                    ini_j <= ini_j + 1'b1;
                end
            end
            if (ini_tv_d && !ini_tv)            // the lanes' registers take the last words now
                ini_tap_done <= 1'b1;
        end
    end

    // ------------------------------------------------------------------ stage 1: issue
    reg [LVW-1:0] li;                           // live-list position
    reg [LWB-1:0] ip;                           // layer
    reg [15:0] ij;                              // issue group within the (cell, layer)
    wire [ENTW-1:0] ent = live[li[LIW-1:0]];
    wire [RWB-1:0] cur_rw = ent[ENTW-1:CLWB];
    wire [CLWB-1:0] cur_clw = ent[CLWB-1:0];
    wire [31:0] cur_r = {{(32-RWB){1'b0}}, cur_rw};
    wire [31:0] cur_cl = {{(32-CLWB){1'b0}}, cur_clw};
    wire [31:0] cur_c = C0 + cur_cl;
    wire [31:0] c0_left = (C0 == 0) ? COLS - 1 : C0 - 1;  // the left neighbour's last column
    wire [31:0] cur_cell = cellno(cur_r, cur_cl, C0);
    wire [31:0] ip32 = {{(32-LWB){1'b0}}, ip};
    wire [31:0] ij32 = {16'd0, ij};
    wire [31:0] nt = {16'd0, ntaps[ip]};
    wire issuing = in_comp && (li < nlive);
    wire last_grp = cnn_cmul(ij32 + 1, G) >= nt;       // c_p = ceil(T_p / G) issue cycles per (cell, layer)
    wire last_pe = issuing && last_grp && (ip32 == L - 1)
                   && ({{(32-LVW){1'b0}}, li} + 1 == {{(32-LVW){1'b0}}, nlive});
    wire bk = bank;

    // lane g's share of the tap lists (tp_l<gg>.hex, word layer * NG + group: {s, q, type} of tap
    // group * G + g) and, for space-invariant programs, its coefficient registers, loaded during
    // initialisation from the lane ROM's first cell (the word arrives a cycle after its address)
    wire [G*12-1:0] lt_ent;                     // this issue's tap descriptor per lane
    wire [G*CB-1:0] lt_cr;                      // ... and its coefficient register
    wire [31:0] lt_a = cnn_cmul(ip32, NG) + ij32;
    wire [31:0] li_a = cnn_cmul({{(32-LWB){1'b0}}, ini_p_d}, NG) + {{(32-NGW){1'b0}}, ini_j_d};
    genvar gt;
    generate
        for (gt = 0; gt < G; gt = gt + 1) begin : g_lane
            localparam [7:0] T1 = 48 + gt / 10, T0 = 48 + gt % 10;
            localparam [8*10-1:0] TAPS_FILE = {"tp_l", T1, T0, ".hex"};
            reg [11:0] rom [0:L*NG-1];
            initial $readmemh(TAPS_FILE, rom);
            assign lt_ent[gt*12 +: 12] = rom[lt_a];
            if (SV == 0) begin : g_creg
                reg [CB-1:0] cr [0:L*NG-1];
                wire [11:0] ie = rom[li_a];
                wire unused_ie = &{1'b0, ie[11:2], 1'b0};
                always @(posedge clk)
                    if (!ini_tap_done && ini_tv_d)
                        cr[li_a] <= ((ie[1:0] == 2'd1) || (ie[1:0] == 2'd3)) ? tm_data[gt*CB +: CB] : {CB{1'b0}};
                assign lt_cr[gt*CB +: CB] = cr[lt_a];
            end else begin : g_nocreg
                assign lt_cr[gt*CB +: CB] = {CB{1'b0}};
            end
        end
    endgenerate

    // lane ROM word of this issue: (local cell * L + layer) * NG + group (lane g holds the
    // group's tap g); during initialisation the register-load sweep of the first cell
    wire [31:0] tm_a32 = init_done ? cnn_cmul(cnn_cmul((TCL != 0) ? cnn_cmul(cur_r, SW) + cur_cl : 0, L) + ip32, NG) + ij32
                                   : cnn_cmul({{(32-LWB){1'b0}}, ini_p}, NG) + {{(32-NGW){1'b0}}, ini_j};
    assign tm_addr = tm_a32[TAW-1:0];
    assign nb_cell = {G{cur_cell[CWB-1:0]}};
    assign frc_cell = cur_cell[CWB-1:0];
    assign frc_p = ip;

    // lane g of this cycle issues tap ij * G + g of layer ip: decode, neighbour, operand address
    reg [31:0] ln_ent [0:G-1];
    reg [1:0] ln_typ [0:G-1];                   // 0 none, 1 self, 2 input, 3 template tap
    reg [1:0] ln_loc [0:G-1];                   // 0 own stripe, 1 left halo, 2 right halo
    reg ln_prs [0:G-1];                         // the neighbour exists (boundary rules)
    reg signed [SB-1:0] ln_hv [0:G-1];          // its halo word (loc 1, 2)
    reg signed [CB-1:0] ln_cr [0:G-1];          // its coefficient register (space-invariant)
    reg [G*4-1:0] nb_slot_r;
    reg [(NRU+1)*MAW-1:0] ra;                   // read address of each u copy (NRU: own copy)
    wire [31:0] dbg_p32 = {{(32-LWB){1'b0}}, dbg_p};
    wire [31:0] dbg_r32 = {{(32-RWB){1'b0}}, dbg_r};
    wire [31:0] dbg_cl32 = {{(32-CLWB){1'b0}}, dbg_cl};
    reg [31:0] a32;
    reg [31:0] tidx, nr, ncol, hx_i, hb, hw_i, hw_c, q;
    reg [3:0] sl, slm;
    reg [1:0] dr, dc;                           // slot row / column, 0..2
    reg row_lo, row_hi, col_lo, col_hi;
    integer g;
    always @* begin
        nb_slot_r = {G*4{1'b0}};
        ra = {(NRU+1)*MAW{1'b0}};
        a32 = 32'd0;
        for (g = 0; g < G; g = g + 1) begin
            tidx = cnn_cmul(ij32, G) + g;
            ln_ent[g] = {20'd0, lt_ent[g*12 +: 12]};
            ln_typ[g] = (issuing && tidx < nt) ? ln_ent[g][1:0] : 2'd0;
            nb_slot_r[g*4 +: 4] = ln_ent[g][11:8];
            q = {26'd0, ln_ent[g][7:2]};
            sl = ln_ent[g][11:8];
            dr = (sl < 4'd3) ? 2'd0 : ((sl < 4'd6) ? 2'd1 : 2'd2);
            slm = sl - {1'b0, dr, 1'b0} - {2'b00, dr};
            dc = slm[1:0];                      // sl - 3 dr
            // neighbour row / column under the boundary rules (open: absent)
            row_lo = (cur_r == 0) && (dr == 2'd0);
            row_hi = (cur_r == ROWS - 1) && (dr == 2'd2);
            col_lo = (cur_c == 0) && (dc == 2'd0);
            col_hi = (cur_c == COLS - 1) && (dc == 2'd2);
            ln_prs[g] = !(((row_lo || row_hi) && BND_R == 0) || ((col_lo || col_hi) && BND_C == 0));
            if (row_lo)
                nr = (BND_R == 1) ? ROWS - 1 : 0;
            else if (row_hi)
                nr = (BND_R == 1) ? 0 : ROWS - 1;
            else
                nr = cur_r + {30'd0, dr} - 1;
            if (col_lo)
                ncol = (BND_C == 1) ? COLS - 1 : 0;
            else if (col_hi)
                ncol = (BND_C == 1) ? 0 : COLS - 1;
            else
                ncol = cur_c + {30'd0, dc} - 1;
            if (!ln_prs[g]) begin
                nr = 0;
                ncol = C0;
            end
            if (PES == 1 || ncol - C0 < SW)     // unsigned: also false left of the stripe
                ln_loc[g] = 2'd0;
            else if (ncol == c0_left)
                ln_loc[g] = 2'd1;
            else
                ln_loc[g] = 2'd2;
            hx_i = cnn_cmul(q, ROWS) + nr;
            ln_hv[g] = (ln_loc[g] == 2'd1) ? hl[hx_i[HXW-1:0]] : hr[hx_i[HXW-1:0]];
            ln_cr[g] = lt_cr[g*CB +: CB];
            if (issuing && ln_loc[g] == 2'd0) begin
                a32 = maddr(bk ? 1 : 0, q, nr, ncol - C0);
                ra[g*MAW +: MAW] = a32[MAW-1:0];
            end
        end
        // idle lanes: the halo sender's words of the next cycle (HALO starts at word 0)
        hb = in_halo ? {{(32-HBW){1'b0}}, halo_base[HBW-1:0]} + HW : 0;
        hw_i = 0;
        hw_c = 0;
        for (g = 0; g < NRU; g = g + 1) begin
            if (g < HW && !(issuing && g < G)) begin
                hw_i = hb + g;
                hw_c = (hw_i < HALO) ? 0 : SW - 1;
                hw_i = (hw_i < HALO) ? hw_i : ((hw_i < 2 * HALO) ? hw_i - HALO : 0);
                a32 = cnn_cmul((bk ? HALO : 0) + hw_i, SW) + hw_c;   // maddr(bank, layer, row, column)
                ra[g*MAW +: MAW] = a32[MAW-1:0];
            end
        end
        a32 = issuing ? maddr(bk ? 1 : 0, ip32, cur_r, cur_cl) : maddr(bk ? 1 : 0, dbg_p32, dbg_r32, dbg_cl32);
        ra[NRU*MAW +: MAW] = a32[MAW-1:0];
    end
    wire [MAW-1:0] ra_w = ra[NRU*MAW +: MAW];
    assign nb_slot = nb_slot_r;

    always @(posedge clk) begin
        if (rst || enter_comp) begin
            li <= {LVW{1'b0}};
            ip <= {LWB{1'b0}};
            ij <= 16'd0;
        end else if (issuing) begin
            if (!last_grp) begin
                ij <= ij + 16'd1;
            end else begin
                ij <= 16'd0;
                if (ip32 == L - 1) begin
                    ip <= {LWB{1'b0}};
                    li <= li + 1'b1;
                end else begin
                    ip <= ip + 1'b1;
                end
            end
        end
    end

    // ------------------------------------------------------------------ state memories
    // one write port shared by every copy: the host load (bank ld_b), else the write-back (~bank)
    wire [31:0] ld_p32 = {{(32-LWB){1'b0}}, ld_p};
    wire [31:0] ld_r32 = {{(32-RWB){1'b0}}, ld_r};
    wire [31:0] ld_cl32 = {{(32-CLWB){1'b0}}, ld_cl};
    wire wb_v;
    wire [31:0] wb_p, wb_r, wb_cl;
    wire [SB-1:0] wb_u;
    wire [VB-1:0] wb_w;
    wire st_we = ld_en || wb_v;
    wire [31:0] st_wa32 = ld_en ? maddr(ld_b ? 1 : 0, ld_p32, ld_r32, ld_cl32) : maddr(bk ? 0 : 1, wb_p, wb_r, wb_cl);
    wire [MAW-1:0] st_wa = st_wa32[MAW-1:0];
    wire [SB-1:0] st_wu = ld_en ? ld_u : wb_u;
    wire [VB-1:0] st_ww = ld_en ? ld_w : wb_w;
    wire [(NRU+1)*SB-1:0] urd;                  // each u copy's read word (of the last cycle)
    genvar gr;
    generate
        for (gr = 0; gr <= NRU; gr = gr + 1) begin : g_ucopy
            reg [SB-1:0] m [0:MEM-1];
            reg [SB-1:0] rd;
            always @(posedge clk) begin
                if (st_we)
                    m[st_wa] <= st_wu;
                rd <= m[ra[gr*MAW +: MAW]];
            end
            assign urd[gr*SB +: SB] = rd;
        end
    endgenerate
    reg [VB-1:0] wmem [0:MEM-1];
    reg [VB-1:0] wrd;
    always @(posedge clk) begin
        if (st_we)
            wmem[st_wa] <= st_ww;
        wrd <= wmem[ra_w];
    end

    // ------------------------------------------------------------------ stage 2: operands, multiply
    // control word carried down the pipeline: {valid, first, last, pe-done, layer, row, col};
    // an empty PE (no live cell) injects its pe-done mark here as COMPUTE starts
    reg [CTW-1:0] s2_ctl;
    reg [1:0] s2_typ [0:G-1];
    reg [1:0] s2_loc [0:G-1];
    reg s2_prs [0:G-1];
    reg signed [SB-1:0] s2_hv [0:G-1];
    reg signed [CB-1:0] s2_cr [0:G-1];
    integer k2;
    always @(posedge clk) begin
        s2_ctl <= {issuing && !rst, ij == 16'd0, last_grp, last_pe || (enter_comp && nlive == {LVW{1'b0}}),
                   ip, cur_rw, cur_clw};
        for (k2 = 0; k2 < G; k2 = k2 + 1) begin
            s2_typ[k2] <= ln_typ[k2];
            s2_loc[k2] <= ln_loc[k2];
            s2_prs[k2] <= ln_prs[k2];
            s2_hv[k2] <= ln_hv[k2];
            s2_cr[k2] <= ln_cr[k2];
        end
    end

    // operands: template taps read u_q (x_q -> y) of the neighbour under the boundary rules
    localparam signed [SB:0] ONE = 1 <<< SF;
    wire signed [OPW-1:0] own_u = {{(OPW-SB+1){urd[NRU*SB+SB-1]}}, urd[NRU*SB +: SB-1]};
    wire signed [OPW-1:0] own_w = {{(OPW-VB+1){wrd[VB-1]}}, wrd[VB-2:0]};
    wire signed [OPW-1:0] frc = (HAS_INPUT != 0) ? {{(OPW-SB+1){frc_data[SB-1]}}, frc_data[SB-2:0]} : {OPW{1'b0}};
    reg signed [CB-1:0] s2_coef [0:K-1];
    reg signed [OPW-1:0] s2_op [0:K-1];
    reg s2_shw [0:K-1];
    reg signed [SB:0] opv;
    integer h1;
    always @* begin
        for (h1 = 0; h1 < K; h1 = h1 + 1) begin
            s2_coef[h1] = {CB{1'b0}};
            s2_op[h1] = {OPW{1'b0}};
            s2_shw[h1] = 1'b0;
        end
        for (h1 = 0; h1 < G; h1 = h1 + 1) begin
            opv = (s2_loc[h1] == 2'd0) ? {urd[h1*SB+SB-1], urd[h1*SB +: SB]} : {s2_hv[h1][SB-1], s2_hv[h1]};
            if (KIND == 2)                      // Chua-Yang output y = clip(x, -1, 1)
                opv = (opv > ONE) ? ONE : ((opv < -ONE) ? -ONE : opv);
            if (!s2_prs[h1] || (HAS_NBR != 0 && !nb_present[h1]))
                opv = {(SB+1){1'b0}};
            case (s2_typ[h1])
                2'd1: begin                     // self tap: d_i w (2nd order) / c_self x
                    s2_coef[h1] = (SV != 0) ? tm_data[h1*CB +: CB] : s2_cr[h1];
                    s2_op[h1] = (SECOND != 0) ? own_w : own_u;
                    s2_shw[h1] = (SECOND != 0);
                end
                2'd2: begin                     // input tap: b_i F
                    s2_coef[h1] = tm_data[h1*CB +: CB];
                    s2_op[h1] = frc;
                end
                2'd3: begin                     // template tap c[p,q,i,s] u_q[nbr(i,s)]
                    s2_coef[h1] = (SV != 0) ? tm_data[h1*CB +: CB] : s2_cr[h1];
                    s2_op[h1] = {{(OPW-SB){opv[SB]}}, opv[SB-1:0]};
                end
                default: ;
            endcase
        end
    end

    // K exact signed CB x OPW-bit products (one hardware multiplier each), aligned to the
    // accumulator binary point (AW bits)
    wire [K*AW-1:0] prod;
    genvar gm;
    generate
        for (gm = 0; gm < K; gm = gm + 1) begin : g_mul
            wire signed [CB+OPW-1:0] mp = $signed({{OPW{s2_coef[gm][CB-1]}}, s2_coef[gm]})
                                          * $signed({{CB{s2_op[gm][OPW-1]}}, s2_op[gm]});
            wire signed [AW-1:0] mx = {{(AW-CB-OPW){mp[CB+OPW-1]}}, mp};
            assign prod[gm*AW +: AW] = s2_shw[gm] ? (mx <<< SH_W) : (mx <<< SH_U);
        end
    endgenerate

    // ------------------------------------------------------------------ stages 3..2+A: adder tree
    // (the cell's own u and w ride along for the round stage)
    reg [CTW-1:0] lv_ctl [0:A];
    reg signed [AW-1:0] lv [0:A][0:K-1];
    reg [SB-1:0] lv_uo [0:A];
    reg [VB-1:0] lv_wo [0:A];
    integer lvl, k4;
    always @(posedge clk) begin
        lv_ctl[0] <= rst ? {CTW{1'b0}} : s2_ctl;
        lv_uo[0] <= urd[NRU*SB +: SB];
        lv_wo[0] <= wrd;
        for (k4 = 0; k4 < K; k4 = k4 + 1)
            lv[0][k4] <= prod[k4*AW +: AW];
        for (lvl = 1; lvl <= A; lvl = lvl + 1) begin
            lv_ctl[lvl] <= rst ? {CTW{1'b0}} : lv_ctl[lvl-1];
            lv_uo[lvl] <= lv_uo[lvl-1];
            lv_wo[lvl] <= lv_wo[lvl-1];
            for (k4 = 0; k4 < K; k4 = k4 + 1)
                lv[lvl][k4] <= ((2 * k4 < K) ? lv[lvl-1][2 * k4] : {AW{1'b0}})
                             + ((2 * k4 + 1 < K) ? lv[lvl-1][2 * k4 + 1] : {AW{1'b0}});
        end
    end

    // ------------------------------------------------------------------ stage 3+A: accumulate
    // the bias word is addressed a stage earlier (its memory has a synchronous read port)
    wire [CTW-1:0] b_ctl;
    generate
        if (A > 0) begin : g_bias_pre
            assign b_ctl = lv_ctl[A-1];
        end else begin : g_bias_pre0
            assign b_ctl = s2_ctl;
        end
    endgenerate
    wire [31:0] b_p32 = {{(32-LWB){1'b0}}, b_ctl[RWB+CLWB +: LWB]};
    wire [31:0] b_cell32 = cellno({{(32-RWB){1'b0}}, b_ctl[CLWB +: RWB]}, {{(32-CLWB){1'b0}}, b_ctl[0 +: CLWB]}, C0);
    assign bias_cell = b_cell32[CWB-1:0];
    assign bias_p = b_p32[LWB-1:0];
    wire [CTW-1:0] a_ctl = lv_ctl[A];
    wire a_v = a_ctl[CTW-1];
    wire a_f = a_ctl[CTW-2];
    wire a_l = a_ctl[CTW-3];
    wire [31:0] a_p = {{(32-LWB){1'b0}}, a_ctl[RWB+CLWB +: LWB]};
    wire [31:0] a_r = {{(32-RWB){1'b0}}, a_ctl[CLWB +: RWB]};
    wire [31:0] a_cl = {{(32-CLWB){1'b0}}, a_ctl[0 +: CLWB]};
    wire signed [63:0] bias64 = (HAS_BIAS != 0) ? ({{(64-AB){bias_data[AB-1]}}, bias_data} <<< SH_U) : 64'sd0;
    wire signed [AW-1:0] bias_al = bias64[AW-1:0];  // fits: AW counts the bias word
    reg signed [AW-1:0] acc;
    wire signed [AW-1:0] acc_n = (a_f ? bias_al : acc) + lv[A][0];
    reg [CTW-1:0] ra_ctl;
    reg signed [63:0] ra_acc;
    reg [SB-1:0] ra_uo;
    reg [VB-1:0] ra_wo;
    always @(posedge clk) begin
        if (a_v)
            acc <= acc_n;
        ra_ctl <= {a_v && a_l && !rst, a_ctl[CTW-2:0]};
        ra_acc <= {{(64-AW){acc_n[AW-1]}}, acc_n};
        ra_uo <= lv_uo[A];
        ra_wo <= lv_wo[A];
    end

    // error-feedback remainders: read (addressed by the accumulate stage) for the round stage,
    // written back with the state; a host load clears its cell's words
    wire [31:0] a_ea = (EF != 0) ? cnn_cmul(cnn_cmul(a_p, ROWS) + a_r, SW) + a_cl : 32'd0;
    wire [SB+VB+2+CTW-1:0] wb_all;
    wire [EWB-1:0] wb_ew;
    wire [EUB-1:0] wb_eu;
    wire [31:0] wb_ea = (EF != 0) ? cnn_cmul(cnn_cmul(wb_p, ROWS) + wb_r, SW) + wb_cl : 32'd0;
    wire [31:0] e_wa = ld_en ? cnn_cmul(cnn_cmul(ld_p32, ROWS) + ld_r32, SW) + ld_cl32 : wb_ea;
    wire e_we = (EF != 0) && (ld_en || wb_v);
    reg signed [EWB-1:0] ewm [0:EMEM-1];        // [layer][row][local column]
    reg signed [EUB-1:0] eum [0:EMEM-1];
    reg signed [EWB-1:0] ew_old;
    reg signed [EUB-1:0] eu_old;
    always @(posedge clk) begin
        if (e_we) begin
            ewm[e_wa] <= ld_en ? {EWB{1'b0}} : wb_ew;
            eum[e_wa] <= ld_en ? {EUB{1'b0}} : wb_eu;
        end
        ew_old <= ewm[a_ea];
        eu_old <= eum[a_ea];
    end

    // ------------------------------------------------------------------ stage 4+A: round / saturate
    wire [31:0] r_p = {{(32-LWB){1'b0}}, ra_ctl[RWB+CLWB +: LWB]};
    wire [31:0] r_r = {{(32-RWB){1'b0}}, ra_ctl[CLWB +: RWB]};
    wire [31:0] r_cl = {{(32-CLWB){1'b0}}, ra_ctl[0 +: CLWB]};
    wire signed [SB-1:0] u_new;
    wire signed [VB-1:0] w_new;
    wire signed [63:0] ew_new, eu_new;
    wire [1:0] ev_new;
    // the dither's index of this update: 2 (layer N + cell) (the velocity cast; + 1 the w -> u cast)
    wire [63:0] r_dix = (DITHER != 0) ? {31'd0, cnn_cmul(r_p, N) + cellno(r_r, r_cl, C0), 1'b0} : 64'd0;
    cnn_update #(.KIND(KIND), .SB(SB), .SF(SF), .VB(VB), .VF(VF), .AB(AB), .AF(AF),
                 .RMODE(RMODE), .OMODE(OMODE), .AMODE(AMODE), .EF(EF), .DITHER(DITHER), .SEED(SEED))
        u_update (.acc(ra_acc), .u_old(ra_uo), .w_old(ra_wo), .step({32'd0, step_no}), .dix(r_dix),
                  .ew_old({{(64-EWB){ew_old[EWB-1]}}, ew_old}), .eu_old({{(64-EUB){eu_old[EUB-1]}}, eu_old}),
                  .u_new(u_new), .w_new(w_new), .ew_new(ew_new), .eu_new(eu_new), .ev(ev_new));

    // ------------------------------------------------------------------ stages 5+A..D: delay, write-back
    reg [ZW-1:0] z [0:NPAD];
    integer kz;
    always @(posedge clk) begin
        z[0] <= {ew_new[EWB-1:0], eu_new[EUB-1:0], ra_ctl[CTW-1] && !rst, ra_ctl[CTW-2:0], u_new, w_new, ev_new};
        for (kz = 1; kz <= NPAD; kz = kz + 1)
            z[kz] <= rst ? {ZW{1'b0}} : z[kz-1];
    end
    wire [ZW-1:0] wb = z[NPAD];
    localparam integer ZT = ZW - EWB - EUB;     // the control and state fields below the remainders
    assign wb_all = wb[ZT-1:0];
    assign wb_v = wb[ZT-1];
    wire wb_e = wb[ZT-4];
    assign wb_ew = wb[ZT + EUB +: EWB];
    assign wb_eu = wb[ZT +: EUB];
    assign wb_p = {{(32-LWB){1'b0}}, wb[SB+VB+2+RWB+CLWB +: LWB]};
    assign wb_r = {{(32-RWB){1'b0}}, wb[SB+VB+2+CLWB +: RWB]};
    assign wb_cl = {{(32-CLWB){1'b0}}, wb[SB+VB+2 +: CLWB]};
    assign wb_u = wb[VB+2 +: SB];
    assign wb_w = wb[2 +: VB];
    wire [1:0] wb_ev = wb[1:0];

    reg done_flag;
    reg [31:0] ev_cnt;
    assign comp_done = done_flag | wb_e;
    assign ev_count = ev_cnt;
    always @(posedge clk) begin
        if (rst || enter_comp) begin
            done_flag <= 1'b0;
            ev_cnt <= 32'd0;
        end else begin
            if (wb_e)
                done_flag <= 1'b1;
            if (wb_v)
                ev_cnt <= ev_cnt + {30'd0, wb_ev};
        end
    end

    assign dbg_u = urd[NRU*SB +: SB];
    assign dbg_w = wrd;

    // ------------------------------------------------------------------ halo exchange
    // word i of the 2 L M this PE sends: i < L M from its left column (to the left neighbour),
    // else from its right column (to the right neighbour); i = layer * M + row in each column.
    // The idle lanes' u copies read them a cycle ahead (see the read addresses above).
    reg [HW*SB-1:0] tx_r;
    integer h;
    always @* begin
        tx_r = {HW*SB{1'b0}};
        for (h = 0; h < HW; h = h + 1)
            tx_r[h*SB +: SB] = urd[h*SB +: SB];
    end
    assign tx_data = tx_r;

    integer hx;
    always @(posedge clk) begin
        if (in_halo) begin
            for (hx = 0; hx < HW; hx = hx + 1) begin
                if (halo_base + hx < HALO)
                    hr[halo_base + hx] <= rx_right[hx*SB +: SB];
                else if (halo_base + hx < 2 * HALO)
                    hl[halo_base + hx - HALO] <= rx_left[hx*SB +: SB];
            end
        end
    end

    // bits of the 32-bit index arithmetic above that the narrower fields do not need
    wire unused = &{1'b0, bias64, lt_a, li_a, fix_cell32, tm_a32, b_ctl, a32, hx_i, slm, cur_cell, b_p32, b_cell32, a_ea, wb_ea, e_wa, st_wa32, ew_new, eu_new,
                    r_dix, wb_all, 1'b0};
endmodule

`default_nettype wire
