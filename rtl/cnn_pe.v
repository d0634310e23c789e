// cnn_pe -- one processing element: owns grid columns [C0, C1) and sweeps them row by row.
//
// docs/microarch.md is the contract. Per step the PE issues, for every non-fixed cell of its
// stripe (row by row, columns ascending) and every layer p, the layer's tap list (self, input,
// then (q, s) ascending; `taps.hex`) G taps per cycle: G = K with space-invariant coefficients
// (registers), G = min(K, W) when they stream from template memory (W words per cycle), i.e.
// c_p = ceil(T_p / G) issue cycles per (cell, layer). Fixed cells are not in the live list and
// cost no cycle. Pipeline (D stages), stage names as prefixes:
//   1 issue  -- tap descriptors, template words and state operands are read
//   2 s2_    -- K multipliers; each product is aligned (sh_u or sh_w) in 64 bits
//   3..2+A   lv_  -- adder tree, A = ceil(log2 K) levels
//   3+A      accumulate (64-bit guard accumulator, + bias on the first group) -> ra_
//   4+A      round / saturate (cnn_update) -> z_[0]
//   5+A..D   z_[1..NPAD] delay, z_[NPAD] is the write-back stage
// The state lives in two banks (read `bank`, write ~bank); neighbour columns of the adjacent PEs
// arrive in the halo buffers during HALO. After its last write-back the PE raises comp_done.
`default_nettype none

module cnn_pe (
    clk,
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
    tm_sel,
    tm_cell,
    tm_p,
    tm_off,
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
    parameter integer C0 = 0;  // first column of the stripe
    parameter integer C1 = 3;  // one past the last column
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
    parameter integer OW = 9;  // coef offset bits
    parameter TAPS_FILE = "taps.hex";
    parameter NTAPS_FILE = "ntaps.hex";

    `include "cnn_fixed.vh"

    localparam integer N = ROWS * COLS;
    localparam integer SW = C1 - C0;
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
    localparam integer NTAP = L * TMAX;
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

    input wire clk;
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
    output wire [G*2-1:0] tm_sel;           // 0 coef, 1 self_coef, 2 input_coef
    output wire [G*CWB-1:0] tm_cell;
    output wire [G*LWB-1:0] tm_p;
    output wire [G*OW-1:0] tm_off;
    input wire [G*CB-1:0] tm_data;
    output wire [CWB-1:0] bias_cell;
    output wire [LWB-1:0] bias_p;
    input wire [AB-1:0] bias_data;
    output wire [CWB-1:0] fix_cell;
    input wire fix_data;
    output wire [G*CWB-1:0] nb_cell;
    output wire [G*4-1:0] nb_slot;
    input wire [G-1:0] nb_present;
    output wire [CWB-1:0] frc_cell;
    output wire [LWB-1:0] frc_p;
    input wire [SB-1:0] frc_data;
    input wire ld_en;
    input wire [RWB-1:0] ld_r;
    input wire [CLWB-1:0] ld_cl;
    input wire [LWB-1:0] ld_p;
    input wire [SB-1:0] ld_u;
    input wire [VB-1:0] ld_w;
    input wire [RWB-1:0] dbg_r;
    input wire [CLWB-1:0] dbg_cl;
    input wire [LWB-1:0] dbg_p;
    output wire [SB-1:0] dbg_u;
    output wire [VB-1:0] dbg_w;
    output wire [31:0] ev_count;

    // ------------------------------------------------------------------ program ROMs, state
    reg [31:0] taps [0:NTAP-1];                 // {off[31:12], s[11:8], q[7:2], type[1:0]}
    reg [15:0] ntaps [0:L-1];                   // T_p
    initial begin
        $readmemh(TAPS_FILE, taps);
        $readmemh(NTAPS_FILE, ntaps);
    end

    reg signed [SB-1:0] um [0:MEM-1];           // u (or x): [bank][layer][row][local column]
    reg signed [VB-1:0] wm [0:MEM-1];           // w
    reg signed [EWB-1:0] ewm [0:EMEM-1];        // error-feedback remainders [layer][row][local column]
    reg signed [EUB-1:0] eum [0:EMEM-1];
    reg signed [SB-1:0] hl [0:HALO-1];          // left neighbour's right column [layer][row]
    reg signed [SB-1:0] hr [0:HALO-1];          // right neighbour's left column
    reg signed [CB-1:0] creg [0:NTAP-1];        // space-invariant coefficient registers
    reg [ENTW-1:0] live [0:NLIVE-1];            // {row, local column} of each non-fixed cell
    reg [LVW-1:0] nlive;

    function integer maddr;                     // local state address
        input integer b;
        input integer p;
        input integer r;
        input integer cl;
        begin
            maddr = ((b * L + p) * ROWS + r) * SW + cl;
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
        begin
            cellno = r * COLS + C0 + cl;
        end
    endfunction

    // ------------------------------------------------------------------ initialisation
    // after reset: build the live list from the fixed mask (one stripe cell per cycle) and, for
    // space-invariant programs, load the coefficient registers from cell 0 (one tap per cycle)
    reg [RWB-1:0] ini_r;
    reg [CLWB-1:0] ini_cl;
    reg [31:0] ini_tap;
    reg ini_live_done, ini_tap_done;
    assign init_done = ini_live_done & ini_tap_done;
    wire [31:0] ini_r32 = {{(32-RWB){1'b0}}, ini_r};
    wire [31:0] ini_cl32 = {{(32-CLWB){1'b0}}, ini_cl};
    wire [31:0] fix_cell32 = cellno(ini_r32, ini_cl32);
    assign fix_cell = fix_cell32[CWB-1:0];
    wire is_fixed = (HAS_FIXED != 0) && fix_data;

    always @(posedge clk) begin
        if (rst) begin
            ini_r <= {RWB{1'b0}};
            ini_cl <= {CLWB{1'b0}};
            nlive <= {LVW{1'b0}};
            ini_live_done <= 1'b0;
        end else if (!ini_live_done) begin
            if (!is_fixed) begin
                live[nlive[LIW-1:0]] <= {ini_r, ini_cl};
                nlive <= nlive + 1'b1;
            end
            if (ini_cl32 == SW - 1) begin
                ini_cl <= {CLWB{1'b0}};
                ini_r <= ini_r + 1'b1;
                if (ini_r32 == ROWS - 1)
                    ini_live_done <= 1'b1;
            end else begin
                ini_cl <= ini_cl + 1'b1;
            end
        end
    end

    wire [31:0] ini_ent = taps[ini_tap];
    wire ini_is_coef = (ini_ent[1:0] == 2'd1) || (ini_ent[1:0] == 2'd3);
    always @(posedge clk) begin
        if (rst) begin
            ini_tap <= 32'd0;
            ini_tap_done <= (SV != 0);          // streamed coefficients need no registers
        end else if (!ini_tap_done) begin
            creg[ini_tap] <= ini_is_coef ? tm_data[CB-1:0] : {CB{1'b0}};
            ini_tap <= ini_tap + 32'd1;
            if (ini_tap == NTAP - 1)
                ini_tap_done <= 1'b1;
        end
    end
    wire [31:0] ini_p32 = ini_tap / TMAX;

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
    wire [31:0] cur_cell = cellno(cur_r, cur_cl);
    wire [31:0] ip32 = {{(32-LWB){1'b0}}, ip};
    wire [31:0] ij32 = {16'd0, ij};
    wire [31:0] nt = {16'd0, ntaps[ip]};
    wire [31:0] ncyc = (nt + G - 1) / G;        // c_p: issue cycles of this (cell, layer)
    wire issuing = in_comp && (li < nlive);
    wire last_grp = (ij32 == ncyc - 1);
    wire last_pe = issuing && last_grp && (ip32 == L - 1)
                   && ({{(32-LVW){1'b0}}, li} + 1 == {{(32-LVW){1'b0}}, nlive});

    // lane g of this cycle issues tap ij * G + g of layer ip
    reg [31:0] ln_ti [0:G-1];                   // tap-list index (ROM / coefficient register)
    reg [31:0] ln_ent [0:G-1];
    reg [1:0] ln_typ [0:G-1];                   // 0 none, 1 self, 2 input, 3 template tap
    reg [G*2-1:0] tm_sel_r;
    reg [G*OW-1:0] tm_off_r;
    reg [G*4-1:0] nb_slot_r;
    integer g, tidx, ti;
    always @* begin
        tm_sel_r = {G*2{1'b0}};
        tm_off_r = {G*OW{1'b0}};
        nb_slot_r = {G*4{1'b0}};
        for (g = 0; g < G; g = g + 1) begin
            tidx = ij32 * G + g;
            ti = ip32 * TMAX + tidx;
            ln_ti[g] = (ti < NTAP) ? ti : 0;
            ln_ent[g] = taps[ln_ti[g]];
            ln_typ[g] = (issuing && tidx < nt) ? ln_ent[g][1:0] : 2'd0;
            tm_sel_r[g*2 +: 2] = (ln_typ[g] == 2'd1) ? 2'd1 : ((ln_typ[g] == 2'd2) ? 2'd2 : 2'd0);
            tm_off_r[g*OW +: OW] = ln_ent[g][12 +: OW];
            nb_slot_r[g*4 +: 4] = ln_ent[g][11:8];
        end
        if (!init_done) begin                   // lane 0 loads the coefficient registers
            tm_sel_r[1:0] = (ini_ent[1:0] == 2'd1) ? 2'd1 : 2'd0;
            tm_off_r[OW-1:0] = ini_ent[12 +: OW];
        end
    end
    wire [31:0] tm_cell32 = init_done ? cur_cell : 32'd0;
    wire [LWB-1:0] tm_p1 = init_done ? ip : ini_p32[LWB-1:0];
    assign tm_sel = tm_sel_r;
    assign tm_off = tm_off_r;
    assign tm_cell = {G{tm_cell32[CWB-1:0]}};
    assign tm_p = {G{tm_p1}};
    assign nb_cell = {G{cur_cell[CWB-1:0]}};
    assign nb_slot = nb_slot_r;
    assign frc_cell = cur_cell[CWB-1:0];
    assign frc_p = ip;

    // operands: template taps read u_q (x_q -> y) of the neighbour under the boundary rules
    reg signed [CB-1:0] ln_coef [0:K-1];
    reg signed [63:0] ln_op [0:K-1];
    reg ln_shw [0:K-1];
    integer h1, q, sl, rr, cc, loc;
    reg present;
    reg signed [63:0] opv;
    reg signed [63:0] own_u, own_w, frc;
    localparam signed [63:0] ONE = 64'sd1 <<< SF;
    always @* begin
        own_u = sx_s(um[maddr(bank ? 1 : 0, ip32, cur_r, cur_cl)]);
        own_w = sx_v(wm[maddr(bank ? 1 : 0, ip32, cur_r, cur_cl)]);
        frc = (HAS_INPUT != 0) ? sx_s(frc_data) : 64'sd0;
        for (h1 = 0; h1 < K; h1 = h1 + 1) begin
            ln_coef[h1] = {CB{1'b0}};
            ln_op[h1] = 64'sd0;
            ln_shw[h1] = 1'b0;
        end
        for (h1 = 0; h1 < G; h1 = h1 + 1) begin
            q = {26'd0, ln_ent[h1][7:2]};
            sl = {28'd0, ln_ent[h1][11:8]};
            rr = cur_r + sl / 3 - 1;
            cc = cur_c + sl % 3 - 1;
            present = 1'b1;
            if (rr < 0) begin
                if (BND_R == 1) rr = ROWS - 1; else if (BND_R == 2) rr = 0; else present = 1'b0;
            end else if (rr >= ROWS) begin
                if (BND_R == 1) rr = 0; else if (BND_R == 2) rr = ROWS - 1; else present = 1'b0;
            end
            if (cc < 0) begin
                if (BND_C == 1) cc = COLS - 1; else if (BND_C == 2) cc = 0; else present = 1'b0;
            end else if (cc >= COLS) begin
                if (BND_C == 1) cc = 0; else if (BND_C == 2) cc = COLS - 1; else present = 1'b0;
            end
            if (HAS_NBR != 0 && !nb_present[h1])
                present = 1'b0;
            if (!present) begin
                rr = 0;
                cc = C0;
            end
            if (PES == 1 || (cc >= C0 && cc < C1))
                loc = 0;                        // own stripe
            else if (cc == (C0 + COLS - 1) % COLS)
                loc = 1;                        // left halo
            else
                loc = 2;                        // right halo
            if (loc == 0)
                opv = sx_s(um[maddr(bank ? 1 : 0, q, rr, cc - C0)]);
            else if (loc == 1)
                opv = sx_s(hl[q * ROWS + rr]);
            else
                opv = sx_s(hr[q * ROWS + rr]);
            if (KIND == 2)                      // Chua-Yang output y = clip(x, -1, 1)
                opv = (opv > ONE) ? ONE : ((opv < -ONE) ? -ONE : opv);
            if (!present)
                opv = 64'sd0;
            case (ln_typ[h1])
                2'd1: begin                     // self tap: d_i w (2nd order) / c_self x
                    ln_coef[h1] = (SV != 0) ? tm_data[h1*CB +: CB] : creg[ln_ti[h1]];
                    ln_op[h1] = (SECOND != 0) ? own_w : own_u;
                    ln_shw[h1] = (SECOND != 0);
                end
                2'd2: begin                     // input tap: b_i F
                    ln_coef[h1] = tm_data[h1*CB +: CB];
                    ln_op[h1] = frc;
                end
                2'd3: begin                     // template tap c[p,q,i,s] u_q[nbr(i,s)]
                    ln_coef[h1] = (SV != 0) ? tm_data[h1*CB +: CB] : creg[ln_ti[h1]];
                    ln_op[h1] = opv;
                end
                default: ;
            endcase
        end
    end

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

    // ------------------------------------------------------------------ stage 2: multiply
    // control word carried down the pipeline: {valid, first, last, pe-done, layer, row, col};
    // an empty PE (no live cell) injects its pe-done mark here as COMPUTE starts
    reg [CTW-1:0] s2_ctl;
    reg signed [CB-1:0] s2_coef [0:K-1];
    reg signed [OPW-1:0] s2_op [0:K-1];
    reg s2_shw [0:K-1];
    integer k2;
    always @(posedge clk) begin
        s2_ctl <= {issuing && !rst, ij == 16'd0, last_grp, last_pe || (enter_comp && nlive == {LVW{1'b0}}),
                   ip, cur_rw, cur_clw};
        for (k2 = 0; k2 < K; k2 = k2 + 1) begin
            s2_coef[k2] <= ln_coef[k2];
            s2_op[k2] <= ln_op[k2][OPW-1:0];
            s2_shw[k2] <= ln_shw[k2];
        end
    end

    // K exact CB x OPW-bit products, aligned to the accumulator binary point in 64 bits
    reg signed [63:0] prod [0:K-1];
    reg [CB+OPW-1:0] pn;
    integer k3;
    always @* begin
        for (k3 = 0; k3 < K; k3 = k3 + 1) begin
            pn = {{OPW{s2_coef[k3][CB-1]}}, s2_coef[k3]} * {{CB{s2_op[k3][OPW-1]}}, s2_op[k3]};
            prod[k3] = {{(64-CB-OPW){pn[CB+OPW-1]}}, pn};
            prod[k3] = s2_shw[k3] ? (prod[k3] <<< SH_W) : (prod[k3] <<< SH_U);
        end
    end

    // ------------------------------------------------------------------ stages 3..2+A: adder tree
    reg [CTW-1:0] lv_ctl [0:A];
    reg signed [63:0] lv [0:A][0:K-1];
    integer lvl, k4;
    always @(posedge clk) begin
        lv_ctl[0] <= rst ? {CTW{1'b0}} : s2_ctl;
        for (k4 = 0; k4 < K; k4 = k4 + 1)
            lv[0][k4] <= prod[k4];
        for (lvl = 1; lvl <= A; lvl = lvl + 1) begin
            lv_ctl[lvl] <= rst ? {CTW{1'b0}} : lv_ctl[lvl-1];
            for (k4 = 0; k4 < K; k4 = k4 + 1)
                lv[lvl][k4] <= ((2 * k4 < K) ? lv[lvl-1][2 * k4] : 64'sd0)
                             + ((2 * k4 + 1 < K) ? lv[lvl-1][2 * k4 + 1] : 64'sd0);
        end
    end

    // ------------------------------------------------------------------ stage 3+A: accumulate
    wire [CTW-1:0] a_ctl = lv_ctl[A];
    wire a_v = a_ctl[CTW-1];
    wire a_f = a_ctl[CTW-2];
    wire a_l = a_ctl[CTW-3];
    wire [31:0] a_p = {{(32-LWB){1'b0}}, a_ctl[RWB+CLWB +: LWB]};
    wire [31:0] a_cell = cellno({{(32-RWB){1'b0}}, a_ctl[CLWB +: RWB]}, {{(32-CLWB){1'b0}}, a_ctl[0 +: CLWB]});
    assign bias_cell = a_cell[CWB-1:0];
    assign bias_p = a_p[LWB-1:0];
    wire signed [63:0] bias_al = (HAS_BIAS != 0) ? ({{(64-AB){bias_data[AB-1]}}, bias_data} <<< SH_U) : 64'sd0;
    reg signed [63:0] acc;
    wire signed [63:0] acc_n = (a_f ? bias_al : acc) + lv[A][0];
    reg [CTW-1:0] ra_ctl;
    reg signed [63:0] ra_acc;
    always @(posedge clk) begin
        if (a_v)
            acc <= acc_n;
        ra_ctl <= {a_v && a_l && !rst, a_ctl[CTW-2:0]};
        ra_acc <= acc_n;
    end

    // ------------------------------------------------------------------ stage 4+A: round / saturate
    wire [31:0] r_p = {{(32-LWB){1'b0}}, ra_ctl[RWB+CLWB +: LWB]};
    wire [31:0] r_r = {{(32-RWB){1'b0}}, ra_ctl[CLWB +: RWB]};
    wire [31:0] r_cl = {{(32-CLWB){1'b0}}, ra_ctl[0 +: CLWB]};
    wire signed [SB-1:0] u_old = um[maddr(bank ? 1 : 0, r_p, r_r, r_cl)];
    wire signed [VB-1:0] w_old = wm[maddr(bank ? 1 : 0, r_p, r_r, r_cl)];
    wire [31:0] r_ea = (EF != 0) ? (r_p * ROWS + r_r) * SW + r_cl : 32'd0;
    wire signed [EWB-1:0] ew_old = ewm[r_ea];
    wire signed [EUB-1:0] eu_old = eum[r_ea];
    wire signed [SB-1:0] u_new;
    wire signed [VB-1:0] w_new;
    wire signed [63:0] ew_new, eu_new;
    wire [1:0] ev_new;
    // the dither's index of this update: 2 (layer N + cell) (the velocity cast; + 1 the w -> u cast)
    wire [63:0] r_dix = (DITHER != 0) ? {31'd0, r_p * N + cellno(r_r, r_cl), 1'b0} : 64'd0;
    cnn_update #(.KIND(KIND), .SB(SB), .SF(SF), .VB(VB), .VF(VF), .AB(AB), .AF(AF),
                 .RMODE(RMODE), .OMODE(OMODE), .AMODE(AMODE), .EF(EF), .DITHER(DITHER), .SEED(SEED))
        u_update (.acc(ra_acc), .u_old(u_old), .w_old(w_old), .step({32'd0, step_no}), .dix(r_dix),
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
    wire wb_v = wb[ZT-1];
    wire wb_e = wb[ZT-4];
    wire [EWB-1:0] wb_ew = wb[ZT + EUB +: EWB];
    wire [EUB-1:0] wb_eu = wb[ZT +: EUB];
    wire [31:0] wb_p = {{(32-LWB){1'b0}}, wb[SB+VB+2+RWB+CLWB +: LWB]};
    wire [31:0] wb_r = {{(32-RWB){1'b0}}, wb[SB+VB+2+CLWB +: RWB]};
    wire [31:0] wb_cl = {{(32-CLWB){1'b0}}, wb[SB+VB+2 +: CLWB]};
    wire [31:0] wb_ea = (EF != 0) ? (wb_p * ROWS + wb_r) * SW + wb_cl : 32'd0;
    wire [SB-1:0] wb_u = wb[VB+2 +: SB];
    wire [VB-1:0] wb_w = wb[2 +: VB];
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

    // ------------------------------------------------------------------ state memory writes
    wire [31:0] ld_p32 = {{(32-LWB){1'b0}}, ld_p};
    wire [31:0] ld_r32 = {{(32-RWB){1'b0}}, ld_r};
    wire [31:0] ld_cl32 = {{(32-CLWB){1'b0}}, ld_cl};
    always @(posedge clk) begin
        if (ld_en) begin
            um[maddr(0, ld_p32, ld_r32, ld_cl32)] <= ld_u;
            um[maddr(1, ld_p32, ld_r32, ld_cl32)] <= ld_u;
            wm[maddr(0, ld_p32, ld_r32, ld_cl32)] <= ld_w;
            wm[maddr(1, ld_p32, ld_r32, ld_cl32)] <= ld_w;
            if (EF != 0) begin                  // a loaded state starts with no remainders
                ewm[(ld_p32 * ROWS + ld_r32) * SW + ld_cl32] <= {EWB{1'b0}};
                eum[(ld_p32 * ROWS + ld_r32) * SW + ld_cl32] <= {EUB{1'b0}};
            end
        end else if (wb_v) begin
            um[maddr(bank ? 0 : 1, wb_p, wb_r, wb_cl)] <= wb_u;
            wm[maddr(bank ? 0 : 1, wb_p, wb_r, wb_cl)] <= wb_w;
            if (EF != 0) begin
                ewm[wb_ea] <= wb_ew;
                eum[wb_ea] <= wb_eu;
            end
        end
    end

    wire [31:0] dbg_p32 = {{(32-LWB){1'b0}}, dbg_p};
    wire [31:0] dbg_r32 = {{(32-RWB){1'b0}}, dbg_r};
    wire [31:0] dbg_cl32 = {{(32-CLWB){1'b0}}, dbg_cl};
    assign dbg_u = um[maddr(bank ? 1 : 0, dbg_p32, dbg_r32, dbg_cl32)];
    assign dbg_w = wm[maddr(bank ? 1 : 0, dbg_p32, dbg_r32, dbg_cl32)];

    // ------------------------------------------------------------------ halo exchange
    // word i of the 2 L M this PE sends: i < L M from its left column (to the left neighbour),
    // else from its right column (to the right neighbour); i = layer * M + row in each column
    reg [HW*SB-1:0] tx_r;
    integer h, hw_i, hw_c;
    always @* begin
        tx_r = {HW*SB{1'b0}};
        for (h = 0; h < HW; h = h + 1) begin
            hw_i = halo_base + h;
            hw_c = (hw_i < HALO) ? 0 : SW - 1;
            hw_i = (hw_i < HALO) ? hw_i : ((hw_i < 2 * HALO) ? hw_i - HALO : 0);
            tx_r[h*SB +: SB] = um[maddr(bank ? 1 : 0, hw_i / ROWS, hw_i % ROWS, hw_c)];
        end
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
    wire unused = &{1'b0, fix_cell32, ini_ent, ini_p32, tm_cell32, cur_cell, a_p, a_cell, r_ea, wb_ea, ew_new, eu_new, r_dix,
                    1'b0};
endmodule

`default_nettype wire
